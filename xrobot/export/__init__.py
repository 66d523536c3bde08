"""Demonstration files in other tools' formats: ``xrobot export DEMO_FILE --format lerobot --out DIR``
writes a LeRobot dataset (format v3.0, :mod:`xrobot.export.lerobot`). The HDF5 file stays the
record; an export is a copy for the neighbouring tools."""

from dataclasses import dataclass

from xrobot.export.lerobot import CODEBASE_VERSION, VIDEO_MODES, ExportResult, export_lerobot
from xrobot.options import option

__all__ = ["CODEBASE_VERSION", "FORMATS", "VIDEO_MODES", "ExportConfig", "ExportResult", "export", "export_lerobot"]

#: Export formats by ``--format`` name.
FORMATS = ("lerobot",)


@dataclass(kw_only=True)
class ExportConfig:
    """Options of ``xrobot export`` (:func:`export`)."""

    demo_file: str = option(positional=True, metavar="DEMO_FILE")
    """An xrobot demo file (xrobot collect / xrobot maze collect)."""
    format: str = "lerobot"
    """Output format: ``lerobot`` (:data:`FORMATS`)."""
    out: str = option(required=True, metavar="DIR")
    """The dataset's directory (absent or empty)."""
    videos: str = option("auto", metavar="MODE")
    """``auto``: the demo videos when every exported demo has one (collections film only their
    first N); ``only``: just the demos that have a video; ``none``: no video."""
    max_episodes: int | None = option(None, metavar="N")
    """Export the first N demos only."""
    fps: int | None = None
    """Frames per second (default: the file's control frequency)."""
    overwrite: bool = False
    """Replace a non-empty --out."""
    progress: bool = True
    """Show a progress bar."""

    def run(self) -> ExportResult:
        """:func:`export` with these options."""
        return export(self.demo_file, self.out, format=self.format, videos=self.videos,
                      max_episodes=self.max_episodes, fps=self.fps, overwrite=self.overwrite,
                      progress=self.progress)


def export(demo_file, out, format: str = "lerobot", **options) -> ExportResult:
    """Export ``demo_file`` to ``out`` in ``format`` (one of :data:`FORMATS`)."""
    from xrobot.errors import bad_choice

    if format not in FORMATS:
        raise bad_choice("export format", format, FORMATS)
    return export_lerobot(demo_file, out, **options)
