"""The ``cflib`` backend: a real Crazyflie over a Crazyradio, tracked by a motion-capture system.

::

    options = CflibOptions(uri="radio://0/80/2M/E7E7E7E7E7", mocap_type="optitrack",
                           mocap_hostname="192.168.1.10", rigid_body="cf1", frame_offset=(0.0, 0.0, 0.0))
    log = CflibBackend(options).fly(load_plan("plan_cfd.json"), trial=0, seed=0)

Modules: :mod:`~windplan.flight.cflib.options` (the validated options), ``sequence`` (the
checks and the flight sequence, no I/O), ``link`` (the Crazyradio and one cflib connection),
``mocap`` (the motion-capture thread), ``flight`` (one real flight, its fail-safes and log),
``clock`` (firmware log clock to host clock) and ``backend`` (:class:`CflibBackend`).

Frames
    The plan is in the world frame; the motion capture (and so the Crazyflie, which flies on
    the poses it is sent) in the *mocap frame*, a pure translation away:
    ``world = mocap + frame_offset`` [m]. The pieces uploaded are the plan's shifted into the
    mocap frame (:func:`~windplan.flight.cflib.sequence.to_mocap_frame`: only the constant coefficients change); the log is
    shifted back, so a :class:`FlightLog` is always in the world frame.

Flight sequence (:meth:`CflibBackend.fly`), as implemented (option names of :class:`CflibOptions`)
    1. Refuse, before any I/O, a plan without Poly4D pieces, one whose trajectory or pieces
       leave the geofence (:class:`Geofence` ``for_plan(plan, geofence_margin_m)``), or whose
       pieces do not fit the nominal 4,096-byte trajectory memory.
    2. For a ``radio://`` URI, look for the Crazyradio with cflib's own USB scan
       (``cflib.drivers.crazyradio.get_serials``); none (or not the one the URI names): FlightError.
    3. Connect to the motion capture (``motioncapture.connect(type, {"hostname": ..., **options})``)
       in a thread and wait for a frame with the rigid body (``mocap_timeout_s``).
    4. Connect (``SyncCrazyflie`` on a cacheless ``Crazyflie``; TOCs and parameter values, within
       ``connect_timeout_s``). Refuse a plan whose pieces do not fit the trajectory memory the
       firmware reports (``cf.mem.get_mems(MemoryElement.TYPE_TRAJ)[0].size``), saying by how many
       bytes and pieces; nothing is written then.
    5. Parameters, each acknowledged by the firmware's echo: ``stabilizer.estimator`` (2, Kalman),
       ``stabilizer.controller`` (2, Mellinger by default), ``commander.enHighLevel = 1`` only if the
       firmware still has it (deprecated since 2023.02), ``locSrv.extQuatStdDev`` (0.06 rad).
    6. Stream every motion-capture pose (mocap frame, at most 100 Hz) as external pose
       (``cf.extpos.send_extpose``) from the motion-capture thread, until the link closes.
    7. ``kalman.resetEstimation`` 1 then 0, and wait until the last 10 values (100 ms apart) of
       ``kalman.varPX/varPY/varPZ`` each span less than 0.001 (``estimator_timeout_s``).
    8. Upload the shifted pieces to the trajectory memory at address 0 (cflib's ``TrajectoryMemory``
       with ``Poly4D`` elements, ``write_data`` with a time-out), read them back and compare, then
       ``define_trajectory(trajectory_id, 0, n_pieces, POLY4D)``.
    9. Start two log blocks at ``log_rate_hz``: ``stateEstimate.{x,y,z,vx,vy,vz}`` (float) and
       ``stateEstimate.{qx,qy,qz,qw}`` (float) + ``gyro.{x,y,z}`` + ``pm.vbat`` (FP16).
    10. Refuse to take off if the battery is below ``low_battery_v``, the vehicle is outside the
        fence (with its floor lowered to the ground), the supervisor reports it tumbled, crashed
        or locked (protocol >= 12), or the take-off height is above the fence.
    11. Fail-safes armed. Arming request, wait ``arm_wait_s``; ``takeoff(ground + takeoff_height_m,
        takeoff_duration_s)`` above the spot where it sits; ``go_to(start)`` at ``goto_speed_mps``
        (at least 0.5 s); settle 0.3 s; ``start_trajectory(trajectory_id, relative=False)``: the
        log's ``t = 0``; wait the trajectory's duration.
    12. ``land(ground + 0.03 m, land_duration_s)``, wait, ``stop()`` (motors off), disarm, stop the
        log blocks, close the link and the motion capture.

Fail-safes (from take-off until the landing starts; each logs its event, then ``landing`` and
``landed``, and lands as in step 12)
    ``tracking_lost``: no frame with the rigid body for longer than ``tracking_timeout_s``;
    ``geofence``: the motion-capture position or the state estimate (world frame) outside the
    fence (the floor lowered to the ground until the trajectory starts); ``low_battery``:
    ``pm.vbat`` below ``low_battery_v`` for 0.5 s in a row (not a single sag);
    ``interrupted``: Ctrl-C. A fail-safe ends the flight early and ``fly`` returns the log
    (``meta["completed"] = False``, ``meta["failsafe"]`` = the kind), except Ctrl-C: after the
    landing :class:`FlightInterrupted` (a ``KeyboardInterrupt``) is raised with the log in its
    ``log`` attribute, so a campaign stops instead of flying its next trial. Ctrl-C during a
    landing (a second one after a Ctrl-C) stops the motors at once. Ctrl-C is taken by a SIGINT handler (when
    ``fly`` runs in the main thread) so that it never lands inside cflib's locks. A lost radio
    link cannot be landed from: FlightError, with the log in its ``log`` attribute. Any other
    error while airborne lands first, then propagates.

The log
    ``t`` is ``log_clock(t_end, log_rate_hz)`` from the ``start_trajectory`` command, ``t_end`` the
    plan's duration, or the time the fail-safe fired (no samples if it fired before the start).
    Logged samples carry the firmware's millisecond clock, mapped onto the host clock by the
    smallest (host receive - firmware) difference; they are resampled onto ``t`` (linear, slerp
    for the attitude). ``position`` and ``velocity`` are the state estimate (world frame),
    ``attitude`` its quaternion ``(x, y, z, w)``, ``angular_velocity`` the gyro [deg/s -> rad/s],
    ``target`` the plan's trajectory at ``t``. Events' ``t`` are on the same clock (negative
    before the start; if the trajectory never started, relative to when it was due).
    ``meta["commands"]`` lists every parameter set and command sent, in order, with times
    (``param_skipped`` for ``commander.enHighLevel`` on a firmware without it).

Dry run (``CflibOptions(dry_run=True)``)
    Never opens the radio: step 1, the pieces packed with :func:`~windplan.planning.pack_poly4d`
    against the nominal 4,096-byte memory, and, if ``dry_run_mocap``, step 3 (whose ground
    position then places the take-off, refused as in step 10 if outside the fence). Returns a log
    with **no samples** (nothing flew), ``meta["dry_run"] = True``, ``completed = False``,
    ``meta["commands"]``: the parameter sets and commands steps 5-12 would send, in order
    (``commander.enHighLevel`` marked ``only_if_in_toc``), ``meta["upload"]`` (pieces, bytes,
    memory, free bytes, the packed bytes' CRC-32), ``meta["timeline"]`` and ``takeoff_spot``.

cflib and motioncapture are imported only when a flight, a probe or a motion-capture check runs; without them
FlightError says ``pip install -e ".[flight]"``.
"""

from windplan.flight.cflib.backend import CflibBackend
from windplan.flight.cflib.flight import FlightInterrupted
from windplan.flight.cflib.link import check_radio
from windplan.flight.cflib.options import CONTROLLERS, ESTIMATORS, LOG_RATES_HZ, CflibOptions
from windplan.flight.cflib.sequence import to_mocap_frame

__all__ = ["CONTROLLERS", "ESTIMATORS", "LOG_RATES_HZ", "CflibBackend", "CflibOptions", "FlightInterrupted",
           "check_radio", "to_mocap_frame"]
