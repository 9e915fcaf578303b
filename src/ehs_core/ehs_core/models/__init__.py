"""Plant models: the valve-controlled EHSS (2.6) and the pump-controlled EHA (2.15)."""
from .eha import EHAModel, EHAParams
from .valve import ValveModel, ValveParams

__all__ = ["EHAModel", "EHAParams", "ValveModel", "ValveParams"]
