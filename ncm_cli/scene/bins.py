"""The paper's scene size bins (Tables 1-2): Gibson-like and Matterport3D-like, by free area
(``explorable_area_m2``: the free area a team can map)."""

from __future__ import annotations

from ncm_cli.errors import NcmError
from ncm_cli.scene._common import main_component
from ncm_cli.types import Scene

# Upper free-area limits (m2) that define the paper's bins; the last bin of a family is open.
# These are the paper's definitions, not tunables: conf `procedural.bins` says which area range
# the generator aims for inside each of them.
PAPER_BINS: dict[str, list[tuple[str, float]]] = {
    "gibson": [("small", 35.0), ("middle", 70.0), ("large", float("inf"))],
    "mp3d": [("mp3d-small", 100.0), ("mp3d-middle", 300.0), ("mp3d-large", float("inf"))],
}


def explorable_area_m2(scene: Scene) -> float:
    """Free area of the largest 8-connected free region: what a team started there can map."""
    return float(main_component(scene.free).sum()) * scene.geometry.resolution**2


def size_bin(area_m2: float, family: str = "gibson") -> str:
    """The paper's bin name for a scene of this free area: small/middle/large or mp3d-*."""
    if family not in PAPER_BINS:
        raise NcmError(f"unknown scene family '{family}'; valid families: {', '.join(PAPER_BINS)}")
    for name, upper in PAPER_BINS[family]:
        if area_m2 < upper:
            return name
    raise AssertionError("the last bin is open")


def bin_family(bin_name: str) -> str:
    for family, bins in PAPER_BINS.items():
        if bin_name in (name for name, _ in bins):
            return family
    raise NcmError(f"unknown size bin '{bin_name}'; valid bins: {', '.join(all_bins())}")


def all_bins() -> list[str]:
    return [name for bins in PAPER_BINS.values() for name, _ in bins]


def scene_bin(scene: Scene) -> str:
    """Bin name for tables: a procedural scene reports the bin it was generated for, any other
    scene the Gibson bin of its explorable (main connected) free area."""
    if scene.source.startswith("procedural:"):
        return scene.source.split(":")[1]
    return size_bin(explorable_area_m2(scene), "gibson")
