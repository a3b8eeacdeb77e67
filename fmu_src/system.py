"""The co-simulated system SledgeOnSnow: the FMPy container FMU and the SSP 1.0 file.

Both connect the Sledge's segment poses to SkiSnowContact's inputs and SkiSnowContact's forces and
torques to the Sledge's inputs, from the one variable table. Order matters for the container
(FMPy 0.3.32 updates connections in list order, after all components stepped on the previous
values): poses first, then loads. The contact outputs are direct feedthrough, so the loads the
sledge gets are those of the poses just set: each step equals the in-process engine's step
(step1 -> contact -> step2).
"""
from __future__ import annotations

import copy
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from . import variables as V

CONTACT, SLEDGE = "contact", "sledge"


def _names(variables, causality, prefix_ok=lambda n: True):
    return [v.name for v in variables if v.causality == causality and prefix_ok(v.name)]


def connections() -> list[tuple[str, list[str], str, list[str]]]:
    """(from component, variables, to component, variables): poses first, then loads."""
    poses = [v.name for v in V.pose_variables("output")]
    loads = [v.name for v in V.load_variables("output")]
    return [(SLEDGE, poses, CONTACT, poses), (CONTACT, loads, SLEDGE, loads)]


def parameter_targets() -> dict[str, list[str]]:
    """Top-level parameter -> the components that have it (snow and skis: both)."""
    c = {v.name for v in V.contact_variables() if v.causality == "parameter"}
    s = {v.name for v in V.sledge_variables()
         if v.causality == "parameter" or v.name in V.BUILD_INPUTS}
    return {p: [comp for comp, names in ((CONTACT, c), (SLEDGE, s)) if p in names]
            for p in V.SYSTEM_PARAMETERS}


def output_sources() -> dict[str, str]:
    c = {v.name for v in V.contact_variables() if v.causality == "output"}
    return {o: (CONTACT if o in c else SLEDGE) for o in V.SYSTEM_OUTPUTS}


def build_container(contact_fmu: Path, sledge_fmu: Path, out: Path, step: float) -> Path:
    """SledgeOnSnow.fmu: FMPy container with a fixed internal step ``step``."""
    return write_container(
        out, "SledgeOnSnow", "The paper's sledge (Sledge.fmu) on the ski-snow contact "
        "(SkiSnowContact.fmu), co-simulated at a fixed step; reference point track.x/track.y in "
        "the slope frame", {CONTACT: Path(contact_fmu), SLEDGE: Path(sledge_fmu)}, connections(),
        step, stop_time=9.6)


def build_schedule_container(contact_fmu: Path, sledge_fmu: Path, schedule_fmu: Path, out: Path,
                             step: float, stop_time: float, table, parameters: dict | None = None,
                             incline_ref_deg: float = 35.0) -> Path:
    """SledgeOnSnowSchedule.fmu: the FMPy container of SledgeOnSnowSchedule.ssp (the same FMUs,
    connections and start values; see build_schedule_ssp), so that ``fmpy simulate`` runs the
    schedule's turns. The top level exposes the snow and run parameters as SledgeOnSnow does
    (``edge_angle_deg``: the table's first row) and the Sledge's ``actuated`` (1),
    ``incline_ref_deg`` and ``lean_m`` (its start value: the table's first row), and the
    SkierSchedule's ``schedule`` (empty: its built-in table). ``edge_angle_deg`` and ``lean_m``
    build the sledge: with another table give them its first row (``simulate_via_fmu`` does)."""
    sledge = schedule_start(table, incline_ref_deg)
    edge0 = sledge.pop("edge_angle_deg")               # a top-level parameter (SledgeOnSnow's)
    fixed = {SLEDGE: sledge, SCHEDULE: {"schedule": ""}}
    return write_container(
        out, "SledgeOnSnowSchedule", "The paper's sledge on the ski-snow contact with its skier "
        "actions from a schedule table (SkierSchedule.fmu), co-simulated at a fixed step",
        {CONTACT: Path(contact_fmu), SLEDGE: Path(sledge_fmu), SCHEDULE: Path(schedule_fmu)},
        schedule_connections(), step, stop_time, starts={**(parameters or {}), "edge_angle_deg": edge0},
        fixed=fixed)


def write_container(out: Path, name: str, description: str, files: dict, conns: list, step: float,
                    stop_time: float, starts: dict | None = None, fixed: dict | None = None) -> Path:
    """An FMPy container FMU of ``files`` {component: FMU}, connected by ``conns`` in that order,
    the top-level SYSTEM_PARAMETERS (start values from ``starts`` or the components') mapped onto
    every component that has them, the SYSTEM_OUTPUTS, and ``fixed`` {component: {variable:
    value}}: further top-level parameters, each mapped to its component's variable."""
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (Category, CoSimulation, DefaultExperiment, ModelDescription,
                                        ModelVariable, Unit, Unknown)

    starts, fixed = starts or {}, fixed or {}
    mds = {k: read_model_description(f) for k, f in files.items()}
    comps = {k: Component(name=k, filename=Path(f), modelDescription=mds[k]) for k, f in files.items()}
    mv = {k: {v.name: v for v in md.modelVariables} for k, md in mds.items()}

    def f64(v):             # container.json rejects connection type 'Real'
        c = copy.copy(v)
        c.type = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32"}.get(v.type, v.type)
        return c

    links = [Connection(comps[a], [f64(mv[a][n]) for n in na], comps[b], [f64(mv[b][n]) for n in nb])
             for a, na, b, nb in conns]
    table = {v.name: v for v in V.contact_variables() + V.sledge_variables() + V.schedule_variables()}
    top = [ModelVariable(type="Real", name="time", causality="independent", variability="continuous",
                         description="simulation time")]
    mappings = {}

    def parameter(pname, targets, start):
        src = mv[targets[0]][pname]
        v = ModelVariable(type="Integer" if src.type == "Enumeration" else src.type, name=pname,
                          causality="parameter", variability="fixed", start=start,
                          description=table[pname].description)
        v.unit = table[pname].unit
        top.append(v)
        mappings[v] = [(comps[t], mv[t][pname]) for t in targets]

    for pname, targets in parameter_targets().items():
        parameter(pname, targets, str(starts[pname]) if pname in starts else mv[targets[0]][pname].start)
    # the container sets only what it maps (a component starts from its own defaults): the
    # fixed values are top-level parameters of their component's variable
    for comp, values in fixed.items():
        for vname, value in values.items():
            parameter(vname, [comp], str(value))
    outs = []
    for oname, comp in output_sources().items():
        v = ModelVariable(type="Real", name=oname, causality="output", variability="continuous",
                          initial="calculated", description=table[oname].description)
        v.unit = table[oname].unit
        top.append(v)
        outs.append(v)
        mappings[v] = [(comps[comp], mv[comp][oname])]
    units = sorted({v.unit for v in top if getattr(v, "unit", None)})
    md = ModelDescription(
        fmiVersion="2.0", modelName=name, instantiationToken="{" + str(uuid.uuid4()) + "}",
        description=description, author="ski-fmu developers", version="0.1.0",
        generationTool="ski-fmu build (fmpy.container_fmu)", variableNamingConvention="structured",
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=step,
                                  canHandleVariableCommunicationStepSize=True),
        defaultExperiment=DefaultExperiment(startTime="0", stopTime=repr(float(stop_time)),
                                            stepSize="0.01"),
        unitDefinitions=[Unit(name=u) for u in units],
        logCategories=[Category(name="logStatusError"), Category(name="logFMICalls")],
        modelVariables=top)
    md.outputs = [Unknown(variable=v, dependencies=[]) for v in outs]
    md.initialUnknowns = [Unknown(variable=v, dependencies=[]) for v in outs]
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=list(comps.values()), connections=links,
                           variableMappings=mappings)
    with tempfile.TemporaryDirectory(prefix="skifmu_container_") as tmp:
        unzip = Path(tmp) / "unzip"
        unzip.mkdir()
        create_container_fmu(config, unzip, Path(out))
    return Path(out)


def _connector(name: str, kind: str, vtype: str) -> str:
    t = {"Real": "<ssc:Real/>", "Integer": "<ssc:Integer/>", "Enumeration": "<ssc:Integer/>",
         "String": "<ssc:String/>"}[vtype]
    return f'<ssd:Connector name={quoteattr(name)} kind="{kind}">{t}</ssd:Connector>'


def _binding(values: dict) -> str:
    rows = []
    for name, (vtype, value) in values.items():
        if vtype == "Real":
            rows.append(f'<ssv:Parameter name={quoteattr(name)}><ssv:Real value="{float(value)!r}"/></ssv:Parameter>')
        elif vtype in ("Integer", "Enumeration"):
            rows.append(f'<ssv:Parameter name={quoteattr(name)}><ssv:Integer value="{int(value)}"/></ssv:Parameter>')
        else:
            rows.append(f'<ssv:Parameter name={quoteattr(name)}><ssv:String value={quoteattr(str(value))}/></ssv:Parameter>')
    return ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
            '<ssv:ParameterSet version="1.0" name="default"><ssv:Parameters>' + "".join(rows) +
            '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
            '</ssd:ParameterBindings>')


def build_ssp(contact_fmu: Path, sledge_fmu: Path, out: Path, step: float, stop_time: float = 9.6,
              parameters: dict | None = None) -> Path:
    """SledgeOnSnow.ssp (SSP 1.0): SystemStructure.ssd with both FMUs in resources/, inline
    parameter bindings (the variables' start values, overridden by ``parameters``) and the
    fixed-step annotation libcosim needs. Enumeration parameters (``law``) are left out: libcosim
    0.0.6 rejects a parameter set naming one; the FMUs' start value (hypoplastic) applies."""
    parameters = parameters or {}
    comps = {CONTACT: (Path(contact_fmu), V.contact_variables(), parameters),
             SLEDGE: (Path(sledge_fmu), V.sledge_variables(), parameters)}
    return write_ssp(out, "SledgeOnSnow", "The paper's sledge on the ski-snow contact", comps,
                     connections(), step, stop_time)


SCHEDULE = "schedule"


def schedule_start(table, incline_ref_deg: float) -> dict:
    """The actuated Sledge's values for a schedule ``table``: servos on, built at the table's
    first row (edge angle and lean), the inclination referred to ``incline_ref_deg`` (the run's
    edge angle, as the engine's schedule does)."""
    edge0, lean0 = table.at(0.0)
    return {"actuated": 1, "incline_ref_deg": incline_ref_deg, "edge_angle_deg": edge0,
            "lean_m": lean0}


def schedule_connections() -> list[tuple[str, list[str], str, list[str]]]:
    """The SledgeOnSnow connections and the skier actions: schedule -> sledge."""
    actions = [v.name for v in V.schedule_variables() if v.causality == "output"]
    return [*connections(), (SCHEDULE, actions, SLEDGE, actions)]


def build_schedule_ssp(contact_fmu: Path, sledge_fmu: Path, schedule_fmu: Path, out: Path,
                       step: float, stop_time: float, table, parameters: dict | None = None,
                       incline_ref_deg: float = 35.0) -> Path:
    """SledgeOnSnowSchedule.ssp: SledgeOnSnow with skier actions, SkierSchedule.fmu playing
    ``table`` (the :class:`ski_fmu.schedule.Schedule` built into it) into the actuated Sledge's
    ``edge_angle_deg`` and ``lean_m``; the Sledge is built at the table's first row (bound as the
    inputs' start values, so that the order in which a master initialises does not matter) with
    its centre of mass's inclination referred to ``incline_ref_deg`` (the run's edge angle, as
    the engine's schedule does)."""
    parameters = parameters or {}
    sledge = {**parameters, **schedule_start(table, incline_ref_deg)}
    comps = {CONTACT: (Path(contact_fmu), V.contact_variables(), parameters),
             SLEDGE: (Path(sledge_fmu), V.sledge_variables(), sledge),
             SCHEDULE: (Path(schedule_fmu), V.schedule_variables(), {})}
    return write_ssp(out, "SledgeOnSnowSchedule",
                     "The paper's sledge on the ski-snow contact, its skier actions from a schedule "
                     "table", comps, schedule_connections(), step, stop_time)


def write_ssp(out: Path, name: str, description: str, comps: dict, conns: list, step: float,
              stop_time: float) -> Path:
    """An SSP 1.0 file: ``comps`` {component: (FMU path, variable table, parameter values)},
    ``conns`` [(from, variables, to, variables)]. Each component binds its parameters (start
    values unless given; Enumerations left out, see build_ssp), the Sledge also its BUILD_INPUTS;
    its connectors are the parameters, the connected inputs and outputs, and the system
    outputs."""
    connected_in = {}
    connected_out = {}
    for a, na, b, nb in conns:
        connected_out.setdefault(a, set()).update(na)
        connected_in.setdefault(b, set()).update(nb)
    elements = []
    for comp, (path, variables, given) in comps.items():
        rows, values = [], {}
        for v in variables:
            if v.causality == "parameter" and v.type == "Enumeration":
                continue        # libcosim does not see Enumeration variables; the start value applies
            # the Sledge's build inputs are bound as its parameters are, but a connector only
            # where connected: FMPy's SSP master sets every unconnected input connector to 0 at
            # each step, and libcosim applies a binding by the variable's name without one
            bound = v.causality == "parameter" or (v.causality == "input" and v.name in V.BUILD_INPUTS
                                                   and comp == SLEDGE)
            if v.causality == "parameter":
                rows.append(_connector(v.name, "parameter", v.type))
            elif v.causality == "input" and v.name in connected_in.get(comp, ()):
                rows.append(_connector(v.name, "input", v.type))
            elif v.causality == "output" and (v.name in connected_out.get(comp, ())
                                              or v.name in V.SYSTEM_OUTPUTS):
                rows.append(_connector(v.name, "output", v.type))
            if bound:
                values[v.name] = (v.type, given.get(v.name, v.start))
        elements.append(
            f'<ssd:Component name="{comp}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{path.name}"><ssd:Connectors>{"".join(rows)}</ssd:Connectors>'
            f'{_binding(values)}</ssd:Component>')
    lines = [f'<ssd:Connection startElement="{a}" startConnector={quoteattr(x)} endElement="{b}" '
             f'endConnector={quoteattr(y)}/>'
             for a, na, b, nb in conns for x, y in zip(na, nb)]
    ssd = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="{name}"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="{name}" description={quoteattr(description)}>
    <ssd:Elements>{"".join(elements)}</ssd:Elements>
    <ssd:Connections>{"".join(lines)}</ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop_time!r}">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
'''
    out = Path(out)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        for path, _, _ in comps.values():
            z.write(path, f"resources/{path.name}")
    return out
