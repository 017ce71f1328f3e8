<?xml version="1.0"?>
<!--
  quadfl: the wire contract between the offboard ground process and the vehicle.
  Messages 45000-45099: a private range, clear of 0-255, of every message in
  common.xml (which reaches 12920) and of the registry's allocated blocks.
  Field names are the symbols of Spitzer and Michael, "Feedback Linearization
  for Quadrotors with a Learned Acceleration Error Model" (shared/paper): they
  enter the CRC, so do not rename them.  Frames: world ENU (x east, y north,
  z up), body FLU (z along thrust), SI units, unless a description says otherwise.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="FL_MODE">
      <description>What the vehicle's onboard controller is doing; also sent as HEARTBEAT.custom_mode.</description>
      <entry value="0" name="FL_MODE_HOLD">
        <description>Holding hover (s_ff = 0) before the first FL_SNAP_FF arrived.</description>
      </entry>
      <entry value="1" name="FL_MODE_FLY">
        <description>Flying the commanded law with fresh commands from the ground.</description>
      </entry>
      <entry value="2" name="FL_MODE_FAILSAFE">
        <description>No valid command within the hold time: level attitude and a bounded descent from onboard sensing only.</description>
      </entry>
      <entry value="3" name="FL_MODE_DISARMED">
        <description>On the floor, rotors stopped (a landed start begins here; the life cycle needs floor.enabled).</description>
      </entry>
      <entry value="4" name="FL_MODE_ARMED">
        <description>On the floor, rotors idling (after arming, or after a detected landing until the automatic disarm).</description>
      </entry>
      <entry value="5" name="FL_MODE_TAKEOFF">
        <description>Taking off: the spool-up, then the law on the ground's take-off reference, until the ground sends FLY.</description>
      </entry>
      <entry value="6" name="FL_MODE_LAND">
        <description>Landing: the ground's landing reference with the land detector; landed, the vehicle is ARMED again and disarms after lifecycle.disarm_land_s.</description>
      </entry>
    </enum>
    <enum name="FL_ROLE">
      <description>Who sends an FL_HELLO.</description>
      <entry value="1" name="FL_ROLE_VEHICLE">
        <description>The vehicle (SIL or real).</description>
      </entry>
      <entry value="2" name="FL_ROLE_GROUND">
        <description>The offboard ground process.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="45000" name="FL_HELLO">
      <description>Start-up handshake, sent by both sides until answered. A peer whose hashes differ must stop: a different dialect drops messages silently, a different shared configuration (gains, tau_u) breaks the linearization. This message's definition is frozen.</description>
      <field type="uint64_t" name="dialect_hash">First 8 bytes (big-endian) of the SHA-256 of the dialect XML.</field>
      <field type="uint64_t" name="config_hash">First 8 bytes (big-endian) of the SHA-256 of the shared configuration (control section).</field>
      <field type="uint16_t" name="protocol_version">Version of this handshake, 1.</field>
      <field type="uint8_t" name="role" enum="FL_ROLE">Sender role.</field>
    </message>
    <message id="45001" name="FL_SNAP_FF">
      <description>Ground to vehicle: the snap feedforward s_ff of the equation before eq. swff and the yaw reference, computed from the pose stamped time_usec.</description>
      <field type="uint64_t" name="time_usec" units="us">Vehicle time of the pose this was computed from.</field>
      <field type="float[3]" name="s_ff" units="m/s/s/s/s">Snap feedforward s_ff, world frame ENU.</field>
      <field type="float" name="psi" units="rad">Yaw reference, world ENU (from east, counter-clockwise about up).</field>
      <field type="float" name="psi_dot" units="rad/s">Yaw rate reference, about world up.</field>
      <field type="float" name="psi_ddot" units="rad/s/s">Yaw acceleration reference, about world up.</field>
    </message>
    <message id="45002" name="FL_DISTURBANCE">
      <description>Ground to vehicle: the learned acceleration error f_e and its first two time derivatives at the pose stamped time_usec (zero without a learner).</description>
      <field type="uint64_t" name="time_usec" units="us">Vehicle time of the pose this was computed from.</field>
      <field type="float[3]" name="f_e" units="m/s/s">Acceleration error f_e, world frame ENU.</field>
      <field type="float[3]" name="f_e_dot" units="m/s/s/s">Time derivative of f_e, world frame ENU.</field>
      <field type="float[3]" name="f_e_ddot" units="m/s/s/s/s">Second time derivative of f_e, world frame ENU.</field>
    </message>
    <message id="45003" name="FL_VEHICLE_STATE">
      <description>Vehicle to ground, with every pose: the onboard thrust state of the law's dynamic extension.</description>
      <field type="uint64_t" name="time_usec" units="us">Vehicle time of the pose (same as the ODOMETRY it accompanies).</field>
      <field type="float" name="u" units="m/s/s">Estimated thrust acceleration u along body z (FLU).</field>
      <field type="float" name="u_dot" units="m/s/s/s">Time derivative of u.</field>
      <field type="float" name="u_des" units="m/s/s">Commanded thrust acceleration u_des along body z (equals u without a thrust delay model).</field>
      <field type="uint8_t" name="mode" enum="FL_MODE">Onboard controller mode.</field>
    </message>
    <message id="45005" name="FL_ATTITUDE_TARGET">
      <description>Ground to vehicle, for the cascaded baselines (controller so3 or reduced): the position loop's thrust and attitude target for the onboard attitude loop, computed from the pose stamped time_usec. A dialect message rather than SET_ATTITUDE_TARGET: that one's 32-bit millisecond time cannot carry the pose's time_usec that lockstep and staleness checks key on, and its thrust is normalised to an unstated hover thrust.</description>
      <field type="uint64_t" name="time_usec" units="us">Vehicle time of the pose this was computed from.</field>
      <field type="float[4]" name="q_d">Desired attitude quaternion w, x, y, z rotating body FLU vectors into world ENU.</field>
      <field type="float[3]" name="omega_d" units="rad/s">Angular velocity feedforward, desired body frame FLU.</field>
      <field type="float" name="u_d" units="m/s/s">Collective thrust command as an acceleration along body z (thrust over mass).</field>
    </message>
    <message id="45006" name="FL_COMMAND">
      <description>Ground to vehicle: a life-cycle command, the onboard mode asked for (ARMED: arm, DISARMED: disarm, TAKEOFF, LAND, FLY). Without a pose time of its own it travels with the ground's next answer to a pose: in lockstep it takes effect at the tick that answer is delivered, and the vehicle's log keeps it at that tick, so a replay reproduces it. Answered by FL_COMMAND_ACK (and a STATUSTEXT with the reason).</description>
      <field type="uint64_t" name="time_usec" units="us">Vehicle time of the newest pose the ground had seen when it sent this (for logs; not used for validity).</field>
      <field type="uint16_t" name="seq">The ground's command number, echoed in the answer.</field>
      <field type="uint8_t" name="mode" enum="FL_MODE">The mode asked for.</field>
      <field type="uint8_t" name="force">1: disarm even in the air (the rotors stop and it falls); 0 otherwise.</field>
    </message>
    <message id="45007" name="FL_COMMAND_ACK">
      <description>Vehicle to ground: the answer to one FL_COMMAND, at the tick it took effect (the reason, when refused, follows as STATUSTEXT).</description>
      <field type="uint64_t" name="time_usec" units="us">Vehicle time the command was delivered and decided.</field>
      <field type="uint16_t" name="seq">The FL_COMMAND's seq.</field>
      <field type="uint8_t" name="mode" enum="FL_MODE">The mode that was asked for.</field>
      <field type="uint8_t" name="result" enum="MAV_RESULT">ACCEPTED, DENIED, or TEMPORARILY_REJECTED (still spooling up, link not healthy).</field>
      <field type="uint8_t" name="mode_now" enum="FL_MODE">The onboard mode after the command.</field>
    </message>
    <message id="45004" name="SIM_TRUTH">
      <description>Simulator ground truth, written only to the vehicle's log under its own component id, never sent on the link.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="float[3]" name="p" units="m">Position, world ENU.</field>
      <field type="float[3]" name="v" units="m/s">Velocity, world ENU.</field>
      <field type="float[4]" name="q">Attitude quaternion w, x, y, z rotating body FLU vectors into world ENU.</field>
      <field type="float[3]" name="omega" units="rad/s">Angular velocity, body FLU.</field>
      <field type="float" name="u" units="m/s/s">Thrust acceleration the plant produces along body z (total rotor thrust over mass).</field>
    </message>
  </messages>
</mavlink>
