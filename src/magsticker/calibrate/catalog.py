"""A catalog of registered stickers: one versioned JSON file per sticker (``NAME.json``) in
a folder the user chooses. A file whose recorded name is not its file name is refused
(mismatched), as is a corrupt one (`CalibrationError`, see `RegisteredSticker.load`)."""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import CalibrationError
from .registered import RegisteredSticker

NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def check_name(name: str) -> str:
    """``name`` if a catalog may use it as a file name; else raises `CalibrationError`."""
    if not isinstance(name, str) or not NAME.match(name):
        raise CalibrationError(f"sticker name {name!r} is not allowed: use 1 to 64 letters, digits, '_', '-' "
                               "or '.', starting with a letter or digit")
    return name


class Catalog:
    """The registered stickers in ``folder`` (created on the first ``add``)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    def path(self, name: str) -> Path:
        return self.folder / f"{check_name(name)}.json"

    def names(self) -> list[str]:
        if not self.folder.is_dir():
            return []
        return sorted(p.stem for p in self.folder.glob("*.json") if NAME.match(p.stem))

    def add(self, reg: RegisteredSticker, force: bool = False) -> Path:
        """Write ``reg``; an existing better registration of that name is kept unless ``force``."""
        return reg.save(self.path(reg.name), force=force)

    def get(self, name: str) -> RegisteredSticker:
        p = self.path(name)
        if not p.exists():
            raise CalibrationError(f"{p}: no sticker {name!r} is registered in {self.folder} "
                                   f"(have: {', '.join(self.names()) or 'none'})")
        reg = RegisteredSticker.load(p)
        if reg.name != name:
            raise CalibrationError(f"{p}: records sticker {reg.name!r}, not {name!r} (a renamed or copied file?)")
        return reg

    def all(self) -> list[RegisteredSticker]:
        """Every registration; raises on the first corrupt or mismatched file."""
        return [self.get(n) for n in self.names()]
