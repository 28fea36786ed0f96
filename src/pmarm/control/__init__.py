"""Controllers (Sec. 3) behind one protocol, and the registry by name (:mod:`.registry`: one
:class:`~.registry.Law` per law, from which every list of laws derives).

Besides the registered names, ``"package.module:Class"`` names a controller of your own
anywhere a name is accepted (``run_trials``, ``--controllers``, a sweep's ``controller``): the
module is imported (it must be on ``sys.path``/``PYTHONPATH``) and the class built as
``Class(scenario, **settings)``, ``settings`` the scenario's ``[controllers."package.module:Class"]``
table (empty when there is none). It implements the protocol of :mod:`.base`.
"""

import importlib
import inspect

from . import registry
from .barrier import Bound, blf
from .base import Controller, Memory, RefSample
from .computed_torque import ComputedTorque
from .ilbc import ILBC
from .ilc import ILCPD, GradientILC, NormOptimalILC
from .ilsmc import IILSMC
from .impedance import ImpedanceFilter
from .pd import PD
from .practical import PracticalILBC
from .reconstruction import reconstruct
from .registry import LAWS, Law, LawView, register, unregister

__all__ = ["Controller", "Memory", "RefSample", "ILBC", "IILSMC", "PD", "PracticalILBC",
           "ComputedTorque", "ILCPD", "NormOptimalILC", "GradientILC",
           "ImpedanceFilter",
           "Bound", "blf", "reconstruct", "CONTROLLERS", "make_controller", "check_name",
           "user_class", "Law", "LAWS", "register", "unregister"]

#: name -> (class, scenario table holding its settings) of every registered law (a view of
#: :data:`.registry.LAWS`)
CONTROLLERS = LawView(lambda law: (law.cls, law.key))


def user_class(name: str) -> type:
    """The class ``"package.module:Class"`` names, or a one-line ValueError saying why not."""
    module, _, attr = name.partition(":")
    if not module or not attr:
        raise ValueError(f"controller {name!r} must be a registered name "
                         f"({', '.join(CONTROLLERS)}) or 'package.module:Class'")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"controller {name!r}: module {module!r} cannot be imported ({exc}); "
                         f"is it on PYTHONPATH?") from None
    except Exception as exc:  # the module itself fails: say so on one line
        raise ValueError(f"controller {name!r}: importing module {module!r} failed: "
                         f"{type(exc).__name__}: {exc}") from None
    cls = getattr(mod, attr, None)
    if not isinstance(cls, type):
        raise ValueError(f"controller {name!r}: module {module!r} has no class {attr!r}")
    for method in ("start", "step", "finish"):
        if not callable(getattr(cls, method, None)):
            raise ValueError(f"controller {name!r}: {attr} does not implement the controller "
                             f"protocol (no {method}(); see pmarm.control.base)")
    return cls


def check_name(name: str) -> str:
    """``name`` when it names a controller (registered, or a class that imports), else a
    one-line ValueError."""
    if not isinstance(name, str):
        raise ValueError(f"controller must be a name, got {name!r}")
    if ":" in name:
        user_class(name)
    elif name not in LAWS:
        registry.get(name)  # the one error for an unknown name
    return name


def make_controller(name: str, scenario) -> Controller:
    """Controller ``name`` configured from ``scenario`` (one clear error for unknown names)."""
    if isinstance(name, str) and ":" in name:
        cls = user_class(name)
        settings = getattr(scenario, "controllers", {}).get(name, {})
        try:  # the settings against the constructor's signature (its own errors pass through)
            inspect.signature(cls).bind(scenario, **settings)
        except TypeError as exc:
            raise ValueError(f"controllers.{name!r}: {cls.__name__}(scenario, **settings) "
                             f"does not take these settings: {exc}") from None
        ctrl = cls(scenario, **settings)
        for attr, default in (("name", name), ("uses_barrier", False)):
            if not hasattr(ctrl, attr):
                try:
                    setattr(ctrl, attr, default)
                except AttributeError:
                    raise ValueError(f"controller {name!r}: {cls.__name__} needs an attribute "
                                     f"{attr!r} (pmarm.control.base)") from None
        return ctrl
    return registry.get(name).make(scenario)
