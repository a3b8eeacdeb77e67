"""ski-fmu: the ski-snow contact model of Mössner et al. ("Modeling of the Ski-Snow Contact for a
Carved Turn") as a library. SI units, slope frame S (x across, y down the fall line, z out of the
snow) everywhere; see DESIGN.md."""
from .contact import ContactModel, ContactResult, Snow
from .ski import Ski, SkiFileError, load_ski, shipped_skis

__all__ = ["ContactModel", "ContactResult", "Snow", "Ski", "SkiFileError", "load_ski", "shipped_skis"]
__version__ = "0.1.0"
