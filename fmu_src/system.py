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
    s = {v.name for v in V.sledge_variables() if v.causality == "parameter"}
    return {p: [comp for comp, names in ((CONTACT, c), (SLEDGE, s)) if p in names]
            for p in V.SYSTEM_PARAMETERS}


def output_sources() -> dict[str, str]:
    c = {v.name for v in V.contact_variables() if v.causality == "output"}
    return {o: (CONTACT if o in c else SLEDGE) for o in V.SYSTEM_OUTPUTS}


def build_container(contact_fmu: Path, sledge_fmu: Path, out: Path, step: float) -> Path:
    """SledgeOnSnow.fmu: FMPy container with a fixed internal step ``step``."""
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (Category, CoSimulation, DefaultExperiment, ModelDescription,
                                        ModelVariable, Unit, Unknown)

    mds = {CONTACT: read_model_description(contact_fmu), SLEDGE: read_model_description(sledge_fmu)}
    comps = {CONTACT: Component(name=CONTACT, filename=Path(contact_fmu), modelDescription=mds[CONTACT]),
             SLEDGE: Component(name=SLEDGE, filename=Path(sledge_fmu), modelDescription=mds[SLEDGE])}
    mv = {k: {v.name: v for v in md.modelVariables} for k, md in mds.items()}

    def f64(v):             # container.json rejects connection type 'Real'
        c = copy.copy(v)
        c.type = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32"}.get(v.type, v.type)
        return c

    conns = [Connection(comps[a], [f64(mv[a][n]) for n in na], comps[b], [f64(mv[b][n]) for n in nb])
             for a, na, b, nb in connections()]
    table = {v.name: v for v in V.contact_variables() + V.sledge_variables()}
    top = [ModelVariable(type="Real", name="time", causality="independent", variability="continuous",
                         description="simulation time")]
    mappings = {}
    for name, targets in parameter_targets().items():
        src = mv[targets[0]][name]
        v = ModelVariable(type="Integer" if src.type == "Enumeration" else src.type, name=name,
                          causality="parameter", variability="fixed", start=src.start,
                          description=table[name].description)
        v.unit = table[name].unit
        top.append(v)
        mappings[v] = [(comps[t], mv[t][name]) for t in targets]
    outs = []
    for name, comp in output_sources().items():
        v = ModelVariable(type="Real", name=name, causality="output", variability="continuous",
                          initial="calculated", description=table[name].description)
        v.unit = table[name].unit
        top.append(v)
        outs.append(v)
        mappings[v] = [(comps[comp], mv[comp][name])]
    units = sorted({v.unit for v in top if getattr(v, "unit", None)})
    md = ModelDescription(
        fmiVersion="2.0", modelName="SledgeOnSnow", instantiationToken="{" + str(uuid.uuid4()) + "}",
        description="The paper's sledge (Sledge.fmu) on the ski-snow contact (SkiSnowContact.fmu), "
                    "co-simulated at a fixed step; reference point track.x/track.y in the slope frame",
        author="ski-fmu developers", version="0.1.0", generationTool="ski-fmu build (fmpy.container_fmu)",
        variableNamingConvention="structured",
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=step,
                                  canHandleVariableCommunicationStepSize=True),
        defaultExperiment=DefaultExperiment(startTime="0", stopTime="9.6", stepSize="0.01"),
        unitDefinitions=[Unit(name=u) for u in units],
        logCategories=[Category(name="logStatusError"), Category(name="logFMICalls")],
        modelVariables=top)
    md.outputs = [Unknown(variable=v, dependencies=[]) for v in outs]
    md.initialUnknowns = [Unknown(variable=v, dependencies=[]) for v in outs]
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=[comps[CONTACT], comps[SLEDGE]], connections=conns,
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
    comp_vars = {CONTACT: V.contact_variables(), SLEDGE: V.sledge_variables()}
    files = {CONTACT: Path(contact_fmu), SLEDGE: Path(sledge_fmu)}
    connected_in = {b: set(nb) for _, _, b, nb in connections()}
    connected_out = {a: set(na) for a, na, _, _ in connections()}
    elements = []
    for comp, variables in comp_vars.items():
        rows, values = [], {}
        for v in variables:
            if v.causality == "parameter" and v.type == "Enumeration":
                continue        # libcosim does not see Enumeration variables; the start value applies
            if v.causality == "parameter":
                rows.append(_connector(v.name, "parameter", v.type))
                values[v.name] = (v.type, parameters.get(v.name, v.start))
            elif v.causality == "input" and v.name in connected_in.get(comp, ()):
                rows.append(_connector(v.name, "input", v.type))
            elif v.causality == "output" and (v.name in connected_out.get(comp, ())
                                              or v.name in V.SYSTEM_OUTPUTS):
                rows.append(_connector(v.name, "output", v.type))
        elements.append(
            f'<ssd:Component name="{comp}" type="application/x-fmu-sharedlibrary" '
            f'source="resources/{files[comp].name}"><ssd:Connectors>{"".join(rows)}</ssd:Connectors>'
            f'{_binding(values)}</ssd:Component>')
    conns = [f'<ssd:Connection startElement="{a}" startConnector={quoteattr(x)} endElement="{b}" '
             f'endConnector={quoteattr(y)}/>'
             for a, na, b, nb in connections() for x, y in zip(na, nb)]
    ssd = f'''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="SledgeOnSnow"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="SledgeOnSnow" description="The paper's sledge on the ski-snow contact">
    <ssd:Elements>{"".join(elements)}</ssd:Elements>
    <ssd:Connections>{"".join(conns)}</ssd:Connections>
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
        for f in files.values():
            z.write(f, f"resources/{f.name}")
    return out

