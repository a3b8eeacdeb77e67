"""The native Sledge FMU's resources: its sledge configurations, written at build time.

A configuration is what the multibody model is built from and so cannot change in a plain C
host without Python: the two skis, the sledge file, the edge angle the sledge is built at, and
whether it has the skier actions' servos (``ski_fmu.sledge.SledgeModel``). For each one the
FMU carries the MJCF (``sledge-K.xml``, ``SledgeModel.xml``) and, in
``configurations.txt``, what the C start needs of the Python model: the start pose at heading
0 (``SledgeModel.reset(0, 0, bend="howe")``: the skis carved to Howe's radius, pitched level
and lowered onto the snow), the body ids of the segments, the servos' joint addresses, the
skis' segment geometry for the settling's contact and each segment's divergence depth. Every
other parameter (slope, heading, v0, dt, settle_time, snow, law, n_sub, incline_ref_deg, the
lean) is applied by the C code at run time (fmu_src/native/sledge/model.c).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

CONFIG_FILE = "configurations.txt"


@dataclass(frozen=True)
class SledgeConfig:
    """One configuration: shipped names (or paths) of the skis and the sledge, the edge angle
    (deg, > 0) the sledge is built at, servos or not."""
    ski_left: str = "WC"
    ski_right: str = "WC"
    sledge: str = "default"
    edge_angle_deg: float = 35.0
    actuated: bool = False

    @classmethod
    def parse(cls, text: str) -> "SledgeConfig":
        """``LEFT,RIGHT,SLEDGE,EDGE_DEG,ACTUATED`` (``ski-fmu build --sledge-config``)."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != 5:
            raise ValueError(f"--sledge-config {text!r}: five values LEFT,RIGHT,SLEDGE,EDGE_DEG,"
                             "ACTUATED are needed, e.g. WC,WC,default,35,0")
        try:
            edge = float(parts[3])
        except ValueError:
            raise ValueError(f"--sledge-config {text!r}: EDGE_DEG {parts[3]!r} is not a "
                             "number") from None
        if parts[4] not in ("0", "1"):
            raise ValueError(f"--sledge-config {text!r}: ACTUATED must be 0 or 1")
        if not 0.0 < edge < 90.0:
            raise ValueError(f"--sledge-config {text!r}: EDGE_DEG must be in (0, 90)")
        return cls(parts[0], parts[1], parts[2], edge, parts[4] == "1")


def default_configs() -> list[SledgeConfig]:
    """What ``ski-fmu build`` puts into Sledge.fmu: every shipped run (Table 1) with its ski on
    both sides, with and without servos, at its edge angle, and the shipped S-turn's start (its
    first row's edge angle, servos)."""
    from ski_fmu.runs import load_run, shipped_runs
    from ski_fmu.schedule import load_schedule

    from ..build import DEFAULT_SCHEDULE
    out = []
    for name in shipped_runs():
        run = load_run(name)
        for actuated in (False, True):
            out.append(SledgeConfig(run.ski, run.ski, run.sledge, float(run.edge_angle_deg),
                                    actuated))
    first = float(load_schedule(DEFAULT_SCHEDULE).edge_angle_deg[0])
    wc = load_run("WC")
    out.append(SledgeConfig(wc.ski, wc.ski, wc.sledge, first, True))
    return list(dict.fromkeys(out))


def read_configurations(text: str) -> list[SledgeConfig]:
    """The configurations of a ``configurations.txt`` (as ``write_configurations`` wrote it)."""
    out, cur = [], {}
    for line in text.splitlines():
        key, _, rest = line.partition(" ")
        if key == "configuration":
            cur = {}
        elif key in ("ski_left", "ski_right", "sledge"):
            cur[key] = rest
        elif key in ("edge_angle_deg", "actuated"):
            cur[key] = float(rest.split()[1])
        elif key == "end":
            out.append(SledgeConfig(cur["ski_left"], cur["ski_right"], cur["sledge"],
                                    cur["edge_angle_deg"], bool(cur["actuated"])))
    return out


def fmu_configurations(fmu) -> list[SledgeConfig]:
    """The sledge configurations a Sledge.fmu, or a container holding one, was built with."""
    import zipfile
    with zipfile.ZipFile(fmu) as z:
        names = [n for n in z.namelist() if n.endswith(CONFIG_FILE)]
        if not names:
            raise ValueError(f"{fmu} holds no Sledge FMU (no {CONFIG_FILE})")
        return read_configurations(z.read(names[0]).decode("ascii"))


def _numbers(values) -> str:
    values = np.ravel(values)
    return f"{len(values)} " + " ".join(repr(float(v)) for v in values)


def _word(name: str, value: str) -> str:
    if not value or any(ch.isspace() for ch in value) or not value.isprintable():
        raise ValueError(f"{name} {value!r}: a name or path without white space is needed for "
                         "the Sledge FMU's configurations")
    return f"{name} {value}"


def write_configurations(resources: Path, configs: list[SledgeConfig]) -> list[Path]:
    """Write ``configurations.txt`` and one MJCF per configuration into ``resources``; returns
    the files written."""
    from ski_fmu.sledge import LEAN_SHARE, G, RunSetup, SledgeModel
    if not configs:
        raise ValueError("the Sledge FMU needs at least one configuration")
    lines = ["# The sledge configurations of this Sledge.fmu, written by ski-fmu build",
             "# (fmu_src/native/sledge_data.py); read by its C code. Do not edit."]
    files = []
    for k, c in enumerate(configs):
        mbs = SledgeModel(c.ski_left, c.ski_right, c.sledge,
                          RunSetup(edge_angle_deg=c.edge_angle_deg), actuated=c.actuated)
        mbs.reset(0.0, 0.0, bend="howe")           # start_state's reset, at heading 0
        m, d = mbs.model, mbs.data
        if m.ntendon or m.neq:
            raise ValueError(f"configuration {c}: the Sledge FMU takes models without tendons "
                             "or equality constraints")
        mjcf = f"sledge-{k}.xml"
        (resources / mjcf).write_text(mbs.xml, encoding="utf-8")
        files.append(resources / mjcf)
        body = mbs.seg_body.reshape(-1)
        limit = np.stack([s.thickness + 0.25 * (s.width_front + s.width_rear) for s in mbs.skis])
        roll = mbs.roll_qpos if c.actuated else [-1, -1]
        lines += [
            "configuration",
            _word("ski_left", c.ski_left), _word("ski_right", c.ski_right),
            _word("sledge", c.sledge),
            f"edge_angle_deg 1 {c.edge_angle_deg!r}", f"actuated 1 {int(c.actuated)}",
            _word("model", mjcf), f"nq 1 {m.nq}", "qpos " + _numbers(d.qpos),
            "seg_body " + _numbers(body), f"sledge_body 1 {mbs.sledge_body}",
            f"ref_body 1 {mbs.ref_body}",
            f"ref_segment 1 {int(np.flatnonzero(body == mbs.ref_body)[0])}",
            "roll_qpos " + _numbers(roll),
            f"lean_qpos 1 {mbs.lean_qpos if c.actuated else -1}",
            f"incline_qpos 1 {mbs.incline_qpos if c.actuated else -1}",
            f"lean_share 1 {LEAN_SHARE!r}", f"com_lateral 1 {float(mbs.sledge.com_lateral)!r}",
            f"gravity 1 {G!r}",
            "depth_limit " + _numbers(limit),
            "ski_length " + _numbers([s.length for s in mbs.skis]),
            "ski_width_front " + _numbers([s.width_front for s in mbs.skis]),
            "ski_width_rear " + _numbers([s.width_rear for s in mbs.skis]),
            "end"]
    (resources / CONFIG_FILE).write_text("\n".join(lines) + "\n", encoding="ascii")
    files.append(resources / CONFIG_FILE)
    return files
