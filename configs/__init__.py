"""Shipped configuration files: ``defaults.yaml`` (every default, once) and
``scenarios/*.yaml``. Package data, so ``quadfl fly r1_step`` works after a
plain ``pip install .`` from any folder. Loaded by :mod:`configs.schema`."""
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent
DEFAULTS = CONFIG_DIR / "defaults.yaml"
SCENARIO_DIR = CONFIG_DIR / "scenarios"
