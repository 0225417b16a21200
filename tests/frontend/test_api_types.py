"""The committed OpenAPI document and the TypeScript types generated from it match the backend."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_openapi_json_and_schema_d_ts_are_up_to_date() -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("VERGECAL_")}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "openapi.py"), "--check"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, (
        "the dashboard's API types are out of date with the backend: run make api-types\n"
        + proc.stderr
    )
