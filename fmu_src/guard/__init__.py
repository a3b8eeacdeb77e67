"""C guard in front of pythonfmu's library: FMI 2.0 state/causality/range checks with fmi2Error,
bulk Real get/set through a block shared with the Python slave, errors always logged.

Runtime (inside the FMU, cheap imports only): ``attach``, ``Block``.
Build time: ``generate_header``, ``install_guard``, ``compile_guard`` (from ``.build``, imported lazily).
"""
from .attach import BLOCK_MAGIC, BLOCK_VERSION, MESSAGE_SIZE, Block, attach, guard_library_path

_BUILD_NAMES = ("generate_header", "install_guard", "compile_guard", "find_compiler", "GuardBuildError")

__all__ = ["attach", "Block", "guard_library_path", "BLOCK_MAGIC", "BLOCK_VERSION", "MESSAGE_SIZE",
           *_BUILD_NAMES]


def __getattr__(name):
    if name in _BUILD_NAMES:
        from . import build
        return getattr(build, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
