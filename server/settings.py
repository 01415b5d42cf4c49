"""Service settings, read from `VOXPLORE_*` environment variables (pydantic-settings).

VOXPLORE_HOST=127.0.0.1 VOXPLORE_PORT=8000 VOXPLORE_DATA_DIR=data VOXPLORE_API_TOKEN=...
VOXPLORE_RIG_PORT=/dev/ttyACM0 VOXPLORE_RIG_USB_ID=2341:0043 (the lab rig, see docs/rig.md)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal
from urllib.parse import urlsplit

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from hardware.driver_types import RigConfig
from hardware.errors import RigConfigError
from server.origins import OriginPolicy


class Settings(BaseSettings):
    """Everything the service can be told; each field is also `VOXPLORE_<NAME>`.

    Attributes:
        host: interface to bind; loopback unless you mean to expose the service.
        port: TCP port.
        viewer_enabled: start the browser viewer (viser) with the service.
        viewer_port: the viewer's TCP port (0 = any free port; a busy one is skipped upwards).
        data_dir: folder of the SQLite database (sessions, steps, uploaded robots).
        api_token: when set, every call that changes or moves anything needs
            `Authorization: Bearer <token>`; read-only calls stay open.
        max_running_sessions: sessions simulated at once; further started ones queue.
        max_steps: the most control steps one session may ask for.
        max_substeps_per_step: the most physics time steps one control step of a simulated
            session may take (control_interval_s / the robot's time step; the 1 s settle at
            reset counts as a step too). The built-in robots take ≈ 98,700 at 10 s.
        max_voxel_substeps_per_step: the most voxel-substeps (substeps × voxels: the work) one
            control step may take. The built-in robots take ≈ 7.2 million at 10 s (≈ 0.8 s of
            one core); the default allows ≈ 14 times that.
        max_upload_bytes: the largest robot file accepted.
        max_robot_voxels: the largest grid an uploaded robot file may declare, in voxel
            positions (X_Voxels·Y_Voxels·Z_Voxels; the reader's own limit, 256³, caps it). It
            is checked before the file's layers are decoded (a 422 names the count and the
            limit), and it bounds what reading a robot costs: its voxels, its links (at most
            three per voxel) and the XML elements of its file (five per position and 10 000,
            `sim.voxcad.reader.element_limit`). The default, 20 000, holds every VoxCAD and
            evosoro robot (10³ grids and smaller) with room; a robot stored earlier that is
            over it is listed as broken.
        max_robot_cells: the most actuated cells (motor channels) an uploaded robot may have:
            the controller's matrices and every recorded step grow with them. The default, 64,
            is far above the built-in robots' 3–4 and a VoxCAD robot's few active materials.
        max_json_bytes: the largest JSON request body accepted (413 above it).
        cors_origins: origins allowed by CORS (none by default: closed); they also pass the
            origin rule of `server.origins`.
        allowed_hosts: host names the service and the viewer answer besides the loopback names
            and the bound address (e.g. the lab machine's name, `lab-rig.example`).
        public_origins: origins our pages are served from besides the service's and the
            viewer's own ports, e.g. a TLS reverse proxy's `https://lab-rig.example`: their
            pages may change things (the origin rule) and their host names are answered.
        tls_certfile: PEM certificate (chain) the service serves HTTPS with (uvicorn's own
            TLS); with `tls_keyfile`, both or neither. The viewer (viser) has no TLS: with TLS
            on, it binds loopback only, for a reverse proxy to put behind HTTPS.
        tls_keyfile: the certificate's PEM private key (unencrypted).
        shutdown_timeout_s: how long shutdown waits for each worker's step in flight (s).
        worker_nice: niceness added to worker threads (Linux), so that on a machine whose cores
            the simulations fill, the scheduler still serves API requests first.
        log_level: uvicorn's log level for `voxplore serve` ("warning" drops the access log).
        rig_port: serial device of the lab rig that `POST /rig/connect` opens when its body
            names none (e.g. /dev/ttyACM0, or the pty `voxplore rig emulator` prints).
        rig_usb_id: "VID:PID" (hex) of the rig's board, e.g. "2341:0043" for an Uno: after an
            unplug the driver finds the port again by it (it may come back as another node).
        rig_stream_rate_hz: sensor samples per second the rig streams (10–100).
        rig_watchdog_s: host silence after which the rig's firmware vents every chamber (s);
            the driver pings every quarter of it.
        rig_chamber_max_pressure_kpa: over-pressure limit of each chamber (kPa), one per chamber;
            the firmware caps them at 45 kPa whatever is set here.
        rig_settle_s: how long a rig session vents every chamber at its start (s).
        rig_command_margin_s: how long a valve command outlives its control interval (s), so
            that a late next step cannot prolong an inflation by more.
        rig_reconnect_timeout_s: how long the driver tries to win a lost link back (s).
        sweep_cpus: CPUs a sweep (`POST /sweeps`) runs on; default all cores but one, left to
            the service and its sessions.
        sweep_backend: "ray" (a local Ray per sweep) or "pool" (a local process pool).
    """

    model_config = SettingsConfigDict(env_prefix="VOXPLORE_", frozen=True)

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    viewer_enabled: bool = True
    viewer_port: int = Field(8080, ge=0, le=65535)
    data_dir: Path = Path("data")
    api_token: SecretStr | None = None
    max_running_sessions: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=1)
    max_steps: int = Field(100_000, ge=1)
    max_substeps_per_step: int = Field(1_000_000, ge=1)
    max_voxel_substeps_per_step: int = Field(100_000_000, ge=1)
    max_upload_bytes: int = Field(10_000_000, ge=1)
    max_robot_voxels: int = Field(20_000, ge=1)  # the reader never takes more than 256³
    max_robot_cells: int = Field(64, ge=1)
    max_json_bytes: int = Field(1_000_000, ge=1)
    cors_origins: list[str] = Field(default_factory=list)
    allowed_hosts: list[str] = Field(default_factory=list)
    public_origins: list[str] = Field(default_factory=list)
    tls_certfile: Path | None = None
    tls_keyfile: Path | None = None
    shutdown_timeout_s: float = Field(10.0, gt=0)
    worker_nice: int = Field(10, ge=0, le=19)
    log_level: Literal["critical", "error", "warning", "info", "debug"] = "info"
    rig_port: str | None = Field(None, min_length=1)
    rig_usb_id: str | None = Field(None, pattern=r"^[0-9A-Fa-f]{4}:[0-9A-Fa-f]{4}$")
    rig_stream_rate_hz: int = 50
    rig_watchdog_s: float = 1.0
    rig_chamber_max_pressure_kpa: tuple[float, ...] = (35.0, 35.0, 35.0)
    rig_settle_s: float = Field(2.0, gt=0)
    rig_command_margin_s: float = Field(0.5, gt=0)
    rig_reconnect_timeout_s: float = Field(30.0, gt=0)
    sweep_cpus: int = Field(default_factory=lambda: max(1, (os.cpu_count() or 1) - 1), ge=1)
    sweep_backend: Literal["ray", "pool"] = "ray"

    @field_validator("rig_chamber_max_pressure_kpa")
    @classmethod
    def _one_to_four_chambers(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if not 1 <= len(value) <= 4:
            raise ValueError("the rig has 1 to 4 chambers: give one limit per chamber")
        return value

    @field_validator("api_token")
    @classmethod
    def _usable_token(cls, token: SecretStr | None) -> SecretStr | None:
        if token is None:
            return None
        value = token.get_secret_value()
        if not value:
            raise ValueError(
                "VOXPLORE_API_TOKEN is set but empty, which would lock every change; unset it "
                "(no token) or give one"
            )
        if not all("!" <= character <= "~" for character in value):
            raise ValueError(
                "VOXPLORE_API_TOKEN must be printable ASCII without spaces (a client sends it in "
                "an HTTP header), e.g. the output of `python3 -c 'import secrets; "
                "print(secrets.token_urlsafe(24))'`"
            )
        return token

    @field_validator("public_origins")
    @classmethod
    def _origins_are_urls(cls, origins: list[str]) -> list[str]:
        for origin in origins:
            parts = urlsplit(origin)
            if parts.scheme not in ("http", "https") or not parts.hostname or parts.path.strip("/"):
                raise ValueError(
                    f"{origin!r} is not an origin: give scheme://host[:port], e.g. "
                    "https://lab-rig.example"
                )
        return origins

    @model_validator(mode="after")
    def _tls_pair(self) -> Settings:
        if (self.tls_certfile is None) != (self.tls_keyfile is None):
            raise ValueError(
                "TLS needs both VOXPLORE_TLS_CERTFILE and VOXPLORE_TLS_KEYFILE (or neither)"
            )
        return self

    @model_validator(mode="after")
    def _rig_config_is_valid(self) -> Settings:
        try:
            self.rig_config()
        except RigConfigError as error:  # refused when the server starts, not at connect
            raise ValueError(f"invalid rig settings: {error}") from None
        return self

    def rig_config(self) -> RigConfig:
        """The rig driver's configuration these settings ask for."""
        return RigConfig(
            stream_rate_hz=self.rig_stream_rate_hz,
            watchdog_s=self.rig_watchdog_s,
            heartbeat_s=self.rig_watchdog_s / 4,
            chamber_max_pressure_kpa=self.rig_chamber_max_pressure_kpa,
            reconnect_timeout_s=self.rig_reconnect_timeout_s,
        )

    def origin_policy(self, viewer_port: int | None = None) -> OriginPolicy:
        """The origin rule of the service's port and (when running) the viewer's."""
        ports = (self.port,) if viewer_port is None else (self.port, viewer_port)
        public_hosts = tuple(urlsplit(origin).hostname or "" for origin in self.public_origins)
        return OriginPolicy.of(
            self.host,
            ports,
            (*self.allowed_hosts, *public_hosts),
            (*self.cors_origins, *self.public_origins),
        )

    @property
    def viewer_host(self) -> str:
        """The viewer's interface: the service's, or loopback when the service serves TLS
        (viser cannot, so a remote browser reaches it through a TLS reverse proxy only)."""
        return "127.0.0.1" if self.tls_certfile is not None else self.host

    @property
    def database_path(self) -> Path:
        """The SQLite file inside `data_dir`."""
        return self.data_dir / "voxplore.sqlite3"
