"""The policy as an FMI 2.0 co-simulation FMU of the controller.

:func:`write_controller_source` writes a *source* FMU folder: a generated
``modelDescription.xml`` (inputs: the measured states; outputs: the plant
inputs; units; the provenance in ``description`` and in a ``lqrl`` vendor
annotation) and ``sources/`` holding the policy's C code
(:mod:`lqrl.export.c_code`) and the FMI wrapper ``templates/controller.c``.
:func:`build_controller_fmu` compiles it with
:func:`lqrl.plants.fmu_build.build_fmu` (fmpy's CMake project and the
machine's C compiler; nothing is downloaded) into a ``.fmu`` holding the
binary for this platform and the sources.

Value references: the states are ``0 .. n-1``, the inputs ``n .. n+m-1``. The
outputs depend directly on the inputs: reading an output evaluates the policy
at the states set last, so a master sets ``x``, reads ``u`` and steps the
plant with it within one communication step.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
import uuid
from pathlib import Path
from xml.etree import ElementTree as ET

from lqrl._validation import fail
from lqrl.export._spec import PolicySpec
from lqrl.export.c_code import HEADER_NAME, SOURCE_NAME, write_c
from lqrl.io.atomic import atomic_write_text

__all__ = ["WRAPPER_NAME", "build_controller_fmu", "model_description",
           "write_controller_source"]

#: File name of the FMI wrapper in ``sources/``.
WRAPPER_NAME = "controller.c"
_TEMPLATE = Path(__file__).resolve().parent / "templates" / WRAPPER_NAME
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _guid(spec: PolicySpec, identifier: str) -> str:
    key = "|".join([spec.sha256, identifier, *spec.state_names, *spec.input_names,
                    *spec.state_units, *spec.input_units, str(spec.problem), spec.version])
    return "{" + str(uuid.UUID(hex=hashlib.sha256(key.encode()).hexdigest()[:32])) + "}"


def model_description(spec: PolicySpec, identifier: str) -> str:
    """The ``modelDescription.xml`` of the controller FMU."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": identifier, "guid": _guid(spec, identifier),
        "description": "lqrl controller u = h(x): " + "; ".join(spec.provenance()),
        "generationTool": f"lqrl {spec.version}", "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0"})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": identifier, "canHandleVariableCommunicationStepSize": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "false",
        "canNotUseMemoryManagementFunctions": "false"})
    files = ET.SubElement(cs, "SourceFiles")
    for name in (WRAPPER_NAME, SOURCE_NAME):
        ET.SubElement(files, "File", {"name": name})
    units = sorted({u for u in spec.state_units + spec.input_units if u})
    if units:
        defs = ET.SubElement(root, "UnitDefinitions")
        for u in units:
            ET.SubElement(defs, "Unit", {"name": u})
    if spec.dt is not None:
        ET.SubElement(root, "DefaultExperiment", {"startTime": "0", "stepSize": repr(spec.dt)})
    vendor = ET.SubElement(ET.SubElement(root, "VendorAnnotations"), "Tool", {"name": "lqrl"})
    ET.SubElement(vendor, "Policy", {
        "version": spec.version, "kind": spec.kind, "sha256": spec.sha256,
        "problem": spec.problem or "", "dt": "" if spec.dt is None else repr(spec.dt)})
    variables = ET.SubElement(root, "ModelVariables")
    n = spec.nstates
    for i, (name, unit) in enumerate(zip(spec.state_names, spec.state_units)):
        v = ET.SubElement(variables, "ScalarVariable", {
            "name": name, "valueReference": str(i), "causality": "input",
            "variability": "continuous",
            "description": f"measured state {i + 1}, box [{float(spec.state_low[i])!r}, "
                           f"{float(spec.state_high[i])!r}]"})
        ET.SubElement(v, "Real", {**({"unit": unit} if unit else {}), "start": "0"})
    for j, (name, unit) in enumerate(zip(spec.input_names, spec.input_units)):
        v = ET.SubElement(variables, "ScalarVariable", {
            "name": name, "valueReference": str(n + j), "causality": "output",
            "variability": "continuous", "initial": "calculated",
            "description": f"plant input {j + 1} = h(x), in [{float(spec.input_low[j])!r}, "
                           f"{float(spec.input_high[j])!r}]"})
        ET.SubElement(v, "Real", {"unit": unit} if unit else {})
    outputs = ET.SubElement(ET.SubElement(root, "ModelStructure"), "Outputs")
    deps = " ".join(str(i + 1) for i in range(n))
    for j in range(spec.ninputs):
        ET.SubElement(outputs, "Unknown", {"index": str(n + j + 1), "dependencies": deps,
                                           "dependenciesKind": " ".join(["dependent"] * n)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def write_controller_source(spec: PolicySpec, folder: str | os.PathLike[str],
                            model_identifier: str = "lqrl_controller") -> Path:
    """Write the source FMU folder (``modelDescription.xml`` and ``sources/``)."""
    if not isinstance(model_identifier, str) or not _IDENTIFIER.match(model_identifier):
        raise fail("model_identifier", "a C identifier (letters, digits, '_')", model_identifier)
    root = Path(folder)
    sources = root / "sources"
    sources.mkdir(parents=True, exist_ok=True)
    description = model_description(spec, model_identifier)
    atomic_write_text(root / "modelDescription.xml", description)
    write_c(spec, sources)
    guid = ET.fromstring(description.split("\n", 1)[1]).get("guid", "")
    wrapper = _TEMPLATE.read_text(encoding="utf-8").replace("@GUID@", guid)
    atomic_write_text(sources / WRAPPER_NAME, wrapper)
    assert (sources / HEADER_NAME).is_file()
    return root


def build_controller_fmu(spec: PolicySpec, out: str | os.PathLike[str], *,
                         model_identifier: str = "lqrl_controller") -> Path:
    """Generate the source FMU and compile it into the ``.fmu`` file ``out``.

    Returns
    -------
    pathlib.Path
        The absolute path of the FMU.

    Raises
    ------
    DependencyError
        If CMake or the C compiler is missing or the compilation fails.
    """
    from lqrl.plants.fmu_build import build_fmu

    tmp = Path(tempfile.mkdtemp(prefix="lqrl-controller-"))
    try:
        source = write_controller_source(spec, tmp / "source", model_identifier)
        return build_fmu(out, source=source)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
