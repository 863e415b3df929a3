"""The radio link: finding the Crazyradio, one cflib connection with acknowledged parameters,
the trajectory memory and log blocks.

cflib is imported only inside these functions; without it FlightError says how to install
the flight extra.
"""

from __future__ import annotations

import math
import threading
import time
import zlib
from typing import Any
from urllib.parse import urlparse

from windplan.flight.cflib.options import INSTALL_HINT, CflibOptions
from windplan.flight.errors import FlightError
from windplan.planning.crazyflie import Poly4DPiece


def cflib_modules() -> Any:
    """cflib's classes, imported here only."""
    try:
        import cflib.crtp
        from cflib.crazyflie import Crazyflie
        from cflib.crazyflie.log import LogConfig
        from cflib.crazyflie.mem import MemoryElement, Poly4D
        from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
        from cflib.crtp.radiodriver import RadioDriver
    except ImportError as exc:
        raise FlightError(f"the cflib backend needs cflib ({exc}); install the flight extra: {INSTALL_HINT}") from None

    class _Ns:
        pass

    ns = _Ns()
    ns.crtp, ns.Crazyflie, ns.LogConfig = cflib.crtp, Crazyflie, LogConfig
    ns.MemoryElement, ns.Poly4D, ns.SyncCrazyflie, ns.RadioDriver = MemoryElement, Poly4D, SyncCrazyflie, RadioDriver
    return ns


def check_radio(uri: str) -> list[str]:
    """Serial numbers of the Crazyradios cflib finds; FlightError if the one ``uri`` needs is not there.

    Only ``radio://`` URIs need one (``radio://<index or serial>/<channel>/<rate>/<address>``).
    """
    if not uri.startswith("radio://"):
        return []
    cflib_modules()
    from cflib.drivers import crazyradio

    try:
        serials = [str(s) for s in crazyradio.get_serials()]
    except Exception as exc:  # noqa: BLE001 (pyusb without a libusb backend, no USB access...)
        raise FlightError(f"cannot look for a Crazyradio ({type(exc).__name__}: {exc}); cflib scans USB with "
                          f"pyusb and libusb") from None
    dongle = urlparse(uri).netloc
    if not serials:
        raise FlightError(f"no Crazyradio found: cflib's USB scan (VID 0x1915, PID 0x7777) sees none, so {uri} "
                          f"cannot be reached; plug in a Crazyradio (on Linux also install Bitcraze's udev rules)")
    if dongle.isdigit() and len(dongle) < 10:
        if int(dongle) >= len(serials):
            raise FlightError(f"{uri} asks for Crazyradio #{dongle}, cflib finds {len(serials)}: {serials}")
    elif dongle.upper() not in [s.upper() for s in serials]:
        raise FlightError(f"{uri} asks for the Crazyradio with serial {dongle}; cflib finds {serials}")
    return serials


class Link:
    """One cflib connection: parameters with acknowledgements, the trajectory memory, log blocks."""

    def __init__(self, options: CflibOptions, cf_lib: Any) -> None:
        self.o, self.lib = options, cf_lib
        self.cf = None
        self.scf = None
        self.lost: str | None = None
        self.commands: list[dict[str, Any]] = []

    def record(self, op: str, **kw: Any) -> None:
        self.commands.append({"op": op, "time": time.monotonic(), **kw})

    def connect(self) -> None:
        lib = self.lib
        if lib.RadioDriver not in lib.crtp.CLASSES:
            lib.crtp.init_drivers()
        self.cf = lib.Crazyflie(ro_cache=None, rw_cache=None)
        self.cf.connection_lost.add_callback(self._on_lost)
        self.scf = lib.SyncCrazyflie(self.o.uri, cf=self.cf)
        try:
            self.scf.open_link()
        except Exception as exc:  # noqa: BLE001 (SyncCrazyflie raises a bare Exception with cflib's reason)
            self.scf = None
            raise FlightError(f"could not connect to the Crazyflie at {self.o.uri}: {exc}") from None
        end = time.monotonic() + self.o.connect_timeout_s
        while not self.cf.param.is_updated:
            if time.monotonic() > end:
                raise FlightError(f"the Crazyflie at {self.o.uri} sent its TOCs but not all parameter values "
                                  f"within {self.o.connect_timeout_s} s")
            if self.lost:
                raise FlightError(f"lost the link to {self.o.uri} while connecting: {self.lost}")
            time.sleep(0.01)

    def _on_lost(self, uri: str, msg: str) -> None:
        self.lost = str(msg) or "link lost"

    def close(self) -> None:
        if self.scf is not None:
            try:
                self.scf.close_link()
            finally:
                self.scf = None

    def has_param(self, name: str) -> bool:
        return self.cf.param.toc.get_element_by_complete_name(name) is not None

    def set_param(self, name: str, value: float, optional: bool = False, timeout: float = 2.0) -> None:
        """Set and wait for the firmware's echo of the new value."""
        if not self.has_param(name):
            if optional:
                self.record("param_skipped", name=name, value=value, reason="not in the firmware's param TOC")
                return
            raise FlightError(f"the Crazyflie firmware has no parameter {name!r}; update the firmware")
        group, pname = name.split(".")
        got: dict[str, str] = {}
        done = threading.Event()

        def echo(complete: str, value_s: str) -> None:
            got["value"] = value_s
            done.set()

        self.cf.param.add_update_callback(group=group, name=pname, cb=echo)
        try:
            self.record("param", name=name, value=value)
            self.cf.param.set_value(name, value)
            if not done.wait(timeout):
                raise FlightError(f"no acknowledgement from the Crazyflie for {name} = {value} within {timeout} s")
        finally:
            self.cf.param.remove_update_callback(group=group, name=pname, cb=echo)
        if not math.isclose(float(got["value"]), float(value), rel_tol=1e-6, abs_tol=1e-6):
            raise FlightError(f"the Crazyflie set {name} to {got['value']}, not {value}")

    def trajectory_memory(self) -> Any:
        mems = self.cf.mem.get_mems(self.lib.MemoryElement.TYPE_TRAJ)
        if not mems:
            raise FlightError("the Crazyflie reports no trajectory memory (a firmware without the high-level "
                              "commander?)")
        return mems[0]

    def upload(self, pieces: list[Poly4DPiece], timeout: float) -> bytes:
        """Write the pieces at address 0 with cflib's TrajectoryMemory, read them back, compare."""
        mem = self.trajectory_memory()
        P = self.lib.Poly4D
        mem.trajectory = [P(float(p.duration), P.Poly([float(v) for v in p.x]), P.Poly([float(v) for v in p.y]),
                            P.Poly([float(v) for v in p.z]), P.Poly([float(v) for v in p.yaw])) for p in pieces]
        blob = b"".join(bytes(e.pack()) for e in mem.trajectory)
        result: dict[str, bool] = {}
        done = threading.Event()

        def ok(*_: Any) -> None:
            result["ok"] = True
            done.set()

        def failed(*_: Any) -> None:
            result["ok"] = False
            done.set()

        self.record("upload_trajectory", address=0, pieces=len(pieces), bytes=len(blob), crc32=zlib.crc32(blob))
        mem.write_data(ok, write_failed_cb=failed)
        if not done.wait(timeout) or not result.get("ok"):
            raise FlightError(f"uploading the trajectory ({len(blob)} bytes) to the Crazyflie "
                              f"{'failed' if done.is_set() else f'did not finish within {timeout:.0f} s'}")
        back = self._read(mem, 0, len(blob), timeout)
        if back != blob:
            first = next(i for i in range(len(blob)) if i >= len(back) or back[i] != blob[i])
            raise FlightError(f"the trajectory read back from the Crazyflie differs from the upload at byte {first}")
        return blob

    def _read(self, mem: Any, addr: int, length: int, timeout: float) -> bytes:
        got: dict[str, bytes] = {}
        done = threading.Event()

        def read_cb(m: Any, a: int, data: bytearray) -> None:
            if m.id == mem.id:
                got["data"] = bytes(data)
                done.set()

        def fail_cb(m: Any, a: int, data: bytearray) -> None:
            if m.id == mem.id:
                done.set()

        self.cf.mem.mem_read_cb.add_callback(read_cb)
        self.cf.mem.mem_read_failed_cb.add_callback(fail_cb)
        try:
            self.cf.mem.read(mem, addr, length)
            if not done.wait(timeout) or "data" not in got:
                raise FlightError("reading the trajectory back from the Crazyflie failed")
        finally:
            self.cf.mem.mem_read_cb.remove_callback(read_cb)
            self.cf.mem.mem_read_failed_cb.remove_callback(fail_cb)
        return got["data"]

    def log_block(self, name: str, variables: list[tuple[str, str]], period_ms: float, sink: Any) -> Any:
        lc = self.lib.LogConfig(name=name, period_in_ms=period_ms)
        for var, fetch in variables:
            if self.cf.log.toc.get_element_by_complete_name(var) is None:
                raise FlightError(f"the Crazyflie firmware cannot log {var!r}; update the firmware")
            lc.add_variable(var, fetch)
        try:
            self.cf.log.add_config(lc)
        except (KeyError, AttributeError) as exc:
            raise FlightError(f"the Crazyflie refused log block {name}: {exc}") from None
        lc.data_received_cb.add_callback(sink)
        self.record("log_start", name=name, period_ms=period_ms, variables=[f"{v}:{t}" for v, t in variables])
        lc.start()
        return lc

    def stop_block(self, lc: Any) -> None:
        if self.cf is not None and self.cf.link is not None:
            lc.stop()
            lc.delete()
