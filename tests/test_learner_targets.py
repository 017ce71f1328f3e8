"""tools/learner_targets.py: both training targets recover a known acceleration
error exactly on a synthetic flight, and the command fails in one line on a
folder that is not an r3 strategy folder."""
import numpy as np
import pytest

from tools.learner_targets import main, pairs

G_W = np.array([0.0, 0.0, -9.81])


def synthetic_series(f_w, h=0.01, n=200):
    """Held acceleration per pose period (what the position kernel assumes):
    the modelled part u z + g varies, the true acceleration is it plus ``f_w``."""
    t = np.arange(n) * h
    z = np.array([np.sin(0.3 * t), 0.2 * np.cos(0.5 * t), np.ones(n)]).T
    z /= np.linalg.norm(z, axis=1)[:, None]
    u = 9.81 + np.sin(2.0 * t)
    acc = u[:, None] * z + G_W + f_w
    p = np.zeros((n, 3))
    v = np.zeros((n, 3))
    for k in range(n - 1):
        v[k + 1] = v[k] + h * acc[k]
        p[k + 1] = p[k] + h * v[k] + 0.5 * h * h * acc[k]
    return {"t": t, "p": p, "v": v, "z": z, "psi": np.zeros(n), "u": u}


def test_both_targets_recover_a_constant_acceleration_error():
    f_w = np.array([0.7, -0.2, 0.4])
    s = synthetic_series(f_w)
    for kind in ("velocity", "position"):
        for dT in (0.02, 0.05):
            X, Y, T = pairs(s, kind, dT, G_W, yaw=False)
            assert X.shape[1] == 6 and len(X) == len(Y) == len(T) > 150
            assert T[0] == pytest.approx(s["t"][round(dT / 0.01) * (2 if kind == "position" else 1)])
            np.testing.assert_allclose(Y, np.tile(f_w, (len(Y), 1)), atol=1e-9, err_msg=f"{kind} dT={dT}")


def test_not_an_r3_folder_is_one_line(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no vehicle.tlog" in err[0]
