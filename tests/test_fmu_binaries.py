"""Every binary of the two native contact FMUs, checked without running it (Windows, macOS and
Linux aarch64 cannot run here): its format and architecture, that it exports exactly the FMI
functions the linux x86-64 binary exports, that it imports only its platform's C runtime and
system libraries, and, for Linux, that it needs no glibc newer than 2.17. Parsed with lief (a
test-only dependency). The cross-built ones exist only where zig's C compiler was installed
(the ``cross`` extra); without it these tests skip."""
from __future__ import annotations

import re
import zipfile

import pytest

from fmu_src.native import build as NB

lief = pytest.importorskip("lief", reason="lief (the test extra) parses the FMUs' binaries")
lief.logging.disable()       # its notes on Mach-O load commands it does not parse

NAMES = {2: "SkiSnowContact", 3: "SkiSnowContact3"}
# platform folder -> (format, architecture)
EXPECTED = {
    "linux64": ("ELF", "x86_64"), "x86_64-linux": ("ELF", "x86_64"),
    "aarch64-linux": ("ELF", "aarch64"),
    "win64": ("PE", "x86_64"), "x86_64-windows": ("PE", "x86_64"),
    "darwin64": ("MachO", "x86_64"), "x86_64-darwin": ("MachO", "x86_64"),
    "aarch64-darwin": ("MachO", "arm64"),
}
# what each platform's library may import: the C runtime and the system's libraries, nothing a
# host could lack (no libpython, libgcc_s, libstdc++, a zig runtime)
ALLOWED = {
    "ELF": re.compile(r"(libc|libm|libpthread|libdl)\.so\.\d+|ld-linux[-\w.]*\.so\.\d+"),
    "PE": re.compile(r"(KERNEL32|msvcrt|ucrtbase|api-ms-win-crt-[a-z]+-l1-1-0)\.dll", re.I),
    "MachO": re.compile(r"/usr/lib/libSystem\.B\.dylib"),
}
GLIBC_FLOOR = (2, 17)
MACOS_FLOOR = {"x86_64": (10, 13), "arm64": (11, 0)}


def _binaries(fmu) -> dict[str, bytes]:
    """platform folder -> the library's bytes"""
    with zipfile.ZipFile(fmu) as z:
        return {n.split("/")[1]: z.read(n) for n in z.namelist()
                if n.startswith("binaries/") and not n.endswith("/")}


@pytest.fixture(scope="module")
def binaries(built):
    """version -> {platform folder: bytes} of the session's FMUs; skips unless cross-built."""
    out = {v: _binaries(built[name]) for v, name in NAMES.items()}
    if set(out[3]) == {NB.NATIVE.fmi3}:
        pytest.skip("the FMUs were built without zig's C compiler (pip install -e '.[cross]'): "
                    "linux x86-64 only")
    return out


def _parse(data: bytes):
    b = lief.parse(list(data))
    assert b is not None
    return b


def _format_arch(b) -> tuple[str, str]:
    if isinstance(b, lief.ELF.Binary):
        return "ELF", {lief.ELF.ARCH.X86_64: "x86_64", lief.ELF.ARCH.AARCH64: "aarch64"}.get(
            b.header.machine_type, str(b.header.machine_type))
    if isinstance(b, lief.PE.Binary):
        return "PE", {lief.PE.Header.MACHINE_TYPES.AMD64: "x86_64"}.get(b.header.machine,
                                                                         str(b.header.machine))
    return "MachO", {lief.MachO.Header.CPU_TYPE.X86_64: "x86_64",
                     lief.MachO.Header.CPU_TYPE.ARM64: "arm64"}.get(b.header.cpu_type,
                                                                   str(b.header.cpu_type))


def _exports(b) -> set[str]:
    """The functions the library exports (Mach-O's leading underscore taken off)."""
    if isinstance(b, lief.ELF.Binary):
        names = {s.name for s in b.exported_symbols}
    else:
        names = {e.name for e in b.exported_functions}
    if isinstance(b, lief.MachO.Binary):
        names = {n[1:] if n.startswith("_") else n for n in names}
    return names


def _imports(b) -> set[str]:
    """The shared libraries the library needs (a Mach-O library's own install name left out)."""
    if isinstance(b, lief.PE.Binary):
        return {i.name for i in b.imports}
    if isinstance(b, lief.MachO.Binary):
        return {cmd.name for cmd in b.commands
                if isinstance(cmd, lief.MachO.DylibCommand)
                and cmd.command != lief.MachO.LoadCommand.TYPE.ID_DYLIB}
    return set(b.libraries)


def _macos_min(b) -> tuple[int, ...]:
    """The oldest macOS the library says it loads on (LC_VERSION_MIN_MACOSX or LC_BUILD_VERSION)."""
    v = b.version_min.version if b.has_version_min else b.build_version.minos
    return tuple(v[:2])


def _glibc_versions(b) -> set[tuple[int, ...]]:
    out = set()
    for req in b.symbols_version_requirement:
        for aux in req.get_auxiliary_symbols():
            m = re.fullmatch(r"GLIBC_(\d+(?:\.\d+)*)", aux.name)
            if m:
                out.add(tuple(map(int, m.group(1).split("."))))
    return out


@pytest.mark.parametrize("version", [2, 3])
def test_each_fmu_carries_every_platform_its_fmi_version_names(binaries, version):
    want = {t.folder(version) for t in NB.TARGETS} - {None}
    assert set(binaries[version]) == want
    fmi2_names = {"linux64", "win64", "darwin64"}
    assert want == {p for p in EXPECTED if (p in fmi2_names) == (version == 2)}


@pytest.mark.parametrize("version", [2, 3])
def test_format_architecture_exports_and_imports_of_every_binary(binaries, version):
    _check_binaries(binaries[version], version)


@pytest.mark.parametrize("version", [2, 3])
def test_the_schedule_fmu_has_the_same_binaries_for_every_platform(built, binaries, version):
    """SkierSchedule.fmu and SkierSchedule3.fmu are plain C too (fmu_src/native/schedule): the
    same platforms, exports, imports and glibc floor as the contact FMU of their version."""
    libs = _binaries(built["SkierSchedule" + ("3" if version == 3 else "")])
    assert set(libs) == set(binaries[version])
    _check_binaries(libs, version)
    for folder, data in libs.items():
        b = _parse(data)
        if isinstance(b, lief.ELF.Binary):
            assert max(_glibc_versions(b)) <= GLIBC_FLOOR, folder


@pytest.mark.parametrize("version", [2, 3])
def test_the_sledge_binary_needs_no_glibc_newer_than_mujocos(built, binaries, version):
    """Sledge.fmu / Sledge3.fmu (linux x86-64 only: it carries MuJoCo's linux library) is
    cross-built against glibc 2.27, the floor of the MuJoCo library it bundles, and imports
    libc, libm, libdl."""
    folder = NB.NATIVE.folder(version)
    with zipfile.ZipFile(built["Sledge" + ("3" if version == 3 else "")]) as z:
        folders = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}
        b = _parse(z.read(f"binaries/{folder}/Sledge.so"))
    assert folders == {folder}
    assert _format_arch(b) == ("ELF", "x86_64")
    assert _imports(b) == {"libc.so.6", "libm.so.6", "libdl.so.2"}
    assert max(_glibc_versions(b)) <= (2, 27)


def _check_binaries(libs: dict, version: int) -> None:
    """Format and architecture of every binary, exports equal to the linux x86-64 one's (the
    FMI functions alone), imports of the platform's runtime only."""
    native = _exports(_parse(libs[NB.NATIVE.folder(version)]))
    fmi = {n for n in native if n.startswith(f"fmi{version}")}
    assert len(fmi) == (44 if version == 2 else 75) and native == fmi   # FMI functions only
    for folder, data in libs.items():
        b = _parse(data)
        fmt, arch = _format_arch(b)
        assert (fmt, arch) == EXPECTED[folder], folder
        assert _exports(b) == fmi, f"{folder}: exports differ from the linux x86-64 binary's"
        imports = _imports(b)
        assert imports, folder
        bad = {i for i in imports if not ALLOWED[fmt].fullmatch(i)}
        assert not bad, f"{folder} imports {sorted(bad)}"
        if fmt == "MachO":
            assert _macos_min(b) == MACOS_FLOOR[arch], folder
            if arch == "arm64":     # macOS loads no unsigned arm64 code: the linker's ad-hoc one
                assert b.has_code_signature, folder


@pytest.mark.parametrize("version", [2, 3])
def test_linux_binaries_need_no_glibc_newer_than_2_17(binaries, version):
    for folder, data in binaries[version].items():
        b = _parse(data)
        if isinstance(b, lief.ELF.Binary):
            versions = _glibc_versions(b)
            assert versions and max(versions) <= GLIBC_FLOOR, (folder, sorted(versions))


@pytest.mark.slow
def test_two_builds_give_the_same_bytes(binaries, tmp_path, monkeypatch):
    """A second build from scratch gives every binary byte for byte: the in-memory object cache
    emptied and zig's cache of compiled C files (ZIG_LOCAL_CACHE_DIR) a new folder, so every
    source is compiled again (zig's built C runtimes are reused from its global cache)."""
    monkeypatch.setattr(NB, "_OBJECTS", {})
    monkeypatch.setenv("ZIG_LOCAL_CACHE_DIR", str(tmp_path / "zig-local-cache"))
    for version in NAMES:
        again = _binaries(NB.build_native(tmp_path / "fmus", version, cross=True))
        assert set(again) == set(binaries[version])
        for folder, data in binaries[version].items():
            assert again[folder] == data, f"FMI {version} {folder}: the two builds differ"


def test_without_zig_the_build_names_the_platforms_it_skips(monkeypatch):
    monkeypatch.setattr(NB, "zig_available", lambda: False)
    line = NB.cross_skipped()
    assert line.startswith("skipped aarch64-linux, x86_64-windows, x86_64-darwin, aarch64-darwin:")
    assert "pip install -e '.[cross]'" in line and "\n" not in line
    monkeypatch.setattr(NB, "zig_available", lambda: True)
    assert NB.cross_skipped() is None
