"""Where conf/ is: beside the package in an installed wheel (ncm_cli/conf), or beside it in a
source checkout. Both the composition (config.py) and the schema (config_schema.py) read it."""

from __future__ import annotations

from pathlib import Path

from ncm_cli.errors import NcmError


def config_dir() -> Path:
    """``conf/`` of an installed wheel (packaged as ncm_cli/conf) or of a source checkout."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "conf", here.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise NcmError(f"ncm's config tree is missing (looked in {here / 'conf'} and {here.parent / 'conf'})")
