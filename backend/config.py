"""Service settings: the one place where vergecal reads its environment (``VERGECAL_*``)."""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from backend.auth.secret import check_secret

FRONTEND_DIR = Path(__file__).resolve().parent.parent / "frontend" / "dist"
"""The built dashboard of a checkout (``make frontend``); elsewhere: ``VERGECAL_FRONTEND_DIR``."""

SIMULATED = "sim"
"""Value of ``serial`` that starts the firmware simulator in-process on a pseudo-terminal (with
options after a ``?``: ``backend.sim_controller``)."""


class Settings(BaseSettings):
    """Settings of ``vergecal serve``, from ``VERGECAL_*`` variables or a ``--config`` env file.

    Attributes:
        data_dir: where the database and blobs live.
        host: address to bind; 127.0.0.1 unless a deployment says otherwise.
        port: HTTP port of the dashboard and API.
        cameras: stereo source URL (``hw.cameras.open_source``); default: the simulated rig.
        serial: the canister controller's port URL, or ``"sim"`` for the firmware simulator
            (``"sim?medium=air&load=0.6&time_scale=50"``: its options, ``backend.sim_controller``).
        frontend_dir: the folder whose ``index.html`` is served at ``/``.
        database_url: a SQLAlchemy URL for the store's database (PostgreSQL for a shared lab
            server); None: ``vergecal.db`` in ``data_dir``. The blobs stay in ``data_dir``.
        rig: the rig's name in the calibration store (``vergecal store --rig``'s default).
        medium: what the cameras look through now, ``"air"`` or ``"water"``: the calibration
            slot the rig control and the live pipeline use.
        deg_per_step: camera yaw per logical stepper step, degrees (micro-stepping, gearing).
        secret_key: the key that signs log-in tokens (at least 32 bytes, no placeholder); None:
            a random key generated once into ``data_dir/secret_key`` (mode 0600). Set it when
            several service processes share one PostgreSQL store.
        admin_password: the first admin's password (only used when the store has no user);
            None: a random one, logged once.
        token_ttl_s: lifetime of a log-in token, seconds (default 12 h: a shift).
        login_max_failures: failed log-ins per user name and per client address that block
            further attempts ...
        login_window_s: ... within this sliding window, seconds.
        user_cache_s: longest time a user's role and password state is trusted from memory,
            seconds: the delay before a change made by another process (a second service on
            the same database, a script) ends the user's tokens; changes made through this
            service end them at once. 0: read the user's row on every request.
        alarm_rules: a JSON or YAML file changing the default alarm rules (``docs/monitor.md``);
            None: the defaults.
        telemetry_batch_s: telemetry is written to the store at least this often, seconds.
        telemetry_gap_s: no telemetry for this long is recorded as a gap, seconds.
        telemetry_retention_days: telemetry older than this is deleted; 0 keeps it all.
        live: run the live stereo pipeline (``backend.live``) on the cameras' frames.
        live_range_m: its working depths (min, max), metres: they set the disparity search.
        jobs_parallel: calibration jobs run at once, each in its own worker process.
        jobs_upload_max_bytes: the largest pairs archive ``POST /api/jobs/uploads`` takes (also
            its size once unpacked), bytes.
        viewer: run the 3D viewer (viser: the point cloud and the cameras) with the service.
        viewer_port: its port on ``host`` (0: any free port); a port in use leaves it off.
    """

    model_config = SettingsConfigDict(env_prefix="VERGECAL_", extra="ignore")

    data_dir: Path = Path("./var")
    host: str = "127.0.0.1"
    port: int = 8000
    cameras: str = "sim://?target=scene&medium=water&scale=0.5&fps=5"
    serial: str = SIMULATED
    frontend_dir: Path = FRONTEND_DIR
    database_url: str | None = None
    rig: str = "default"
    medium: Literal["air", "water"] = "water"
    deg_per_step: float = Field(default=5.625, gt=0.0, le=90.0)
    secret_key: SecretStr | None = None
    admin_password: SecretStr | None = Field(default=None, min_length=8)
    token_ttl_s: float = Field(default=12 * 3600.0, gt=0.0)
    login_max_failures: int = Field(default=5, ge=1)
    login_window_s: float = Field(default=60.0, gt=0.0)
    user_cache_s: float = Field(default=1.0, ge=0.0)

    @field_validator("secret_key")
    @classmethod
    def _usable_secret(cls, value: SecretStr | None) -> SecretStr | None:
        if value is not None:
            check_secret(value.get_secret_value())
        return value

    alarm_rules: Path | None = None
    telemetry_batch_s: float = Field(default=1.0, gt=0.0, le=60.0)
    telemetry_gap_s: float = Field(default=2.0, gt=0.0, le=600.0)
    telemetry_retention_days: float = Field(default=90.0, ge=0.0)
    live: bool = True
    live_range_m: tuple[float, float] = (0.5, 10.0)
    jobs_parallel: int = Field(default=1, ge=1, le=4)
    jobs_upload_max_bytes: int = Field(default=500 * 2**20, ge=1)
    viewer: bool = True
    viewer_port: int = Field(default=8080, ge=0, le=65535)

    @field_validator("live_range_m")
    @classmethod
    def _working_range(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not 0.0 < value[0] < value[1]:
            raise ValueError(f"live_range_m must satisfy 0 < min < max, got {list(value)}")
        return value


class ConfigFileError(ValueError):
    """A ``--config`` file that cannot be used: missing, unreadable, a bad line or unknown key."""


_CONFIG_LINE = re.compile(r"^(?:export\s+)?([A-Za-z_][A-Za-z0-9_]*)\s*=")


def check_config_file(path: Path) -> None:
    """Refuse an env-style settings file that is missing, malformed or names an unknown setting.

    The file holds ``VERGECAL_NAME=value`` lines (``export`` before the name is allowed), blank
    lines and ``#`` comments. Values are checked by ``Settings`` itself.

    Raises:
        ConfigFileError: one line naming the file, the line number and, for a misspelt key, the
            nearest valid one (``VERGECAL_CAMERA`` -> ``VERGECAL_CAMERAS``).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigFileError(f"config file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigFileError(f"config file {path} cannot be read: {exc}") from None
    known = [f"VERGECAL_{name.upper()}" for name in Settings.model_fields]
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        match = _CONFIG_LINE.match(stripped)
        if match is None:
            raise ConfigFileError(f"{path}:{number}: expected VERGECAL_NAME=value, got {line!r}")
        key = match.group(1)
        if key not in known:
            guess = (
                key.upper() if key.upper().startswith("VERGECAL_") else f"VERGECAL_{key.upper()}"
            )
            nearest = difflib.get_close_matches(guess, known, n=1, cutoff=0.6)
            hint = f" (did you mean {nearest[0]}?)" if nearest else ""
            raise ConfigFileError(f"{path}:{number}: unknown setting {key}{hint}")


def load_settings(config_file: Path | None = None, **overrides: object) -> Settings:
    """Settings from the environment, an optional env-style ``config_file``, then ``overrides``.

    Raises:
        ConfigFileError: ``check_config_file`` refused the file.
        pydantic.ValidationError: a value is bad (the error's ``loc`` names the setting).
    """
    if config_file is not None:
        check_config_file(config_file)
        base = Settings(_env_file=config_file)  # type: ignore[call-arg]
    else:
        base = Settings()
    return base.model_copy(update={k: v for k, v in overrides.items() if v is not None})
