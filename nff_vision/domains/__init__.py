"""Domains plug into the core through a force model; importing this package registers their models."""
from .nbody import model as _nbody_model  # noqa: F401
from .phyre import classifier as _phyre_classifier  # noqa: F401
from .phyre import model as _phyre_model  # noqa: F401
from .iphyre import model as _iphyre_model  # noqa: F401
from .. import baselines as _baselines  # noqa: F401,E402 - the comparison models
