"""The one registry of control laws: name -> class, its own settings, and what the compiled engines run.

Every place that needs a law by name reads it here: the CLI's ``--controller``
choices, the configuration's check, the robust-laws comparison's rows, and the
compiled engine's choice (:func:`code`, :func:`runs_compiled`).
A user's own law is any :class:`reactionless.control.Controller`; it runs on
the reference loops (the compiled engines take exact built-in types only,
since a subclass may change the law).

The laws themselves live in :mod:`reactionless.control` (eq. 13 and the
baseline) and :mod:`reactionless.singular` (the singularity-robust ones).
"""

from __future__ import annotations

from dataclasses import dataclass

from . import singular
from .qp import GripQP
from .control import Controller, NoReactionless, TaskPriorityRNS
from .errors import ConfigError

__all__ = ["Law", "LAWS", "NAMES", "get", "make", "law_of", "code", "runs_compiled"]


@dataclass(frozen=True)
class Law:
    """A built-in law.

    Attributes
    ----------
    cls : type
        The law's class; its ``name`` attribute is the registry's key.
    settings : tuple of str
        The law's own settings beyond ``K`` and ``feedforward`` (passed by
        :func:`make` when given; the class's defaults otherwise).
    code : int or None
        The law's number in the compiled engine (``cpp/spatial.cpp``'s ``Law``); None for
        a law that only the reference loop runs. A law object may also say it runs there only
        (its ``compiled`` attribute False: ``qp`` with the DAQP solver).
    summary : str
        One line for help texts.
    singularity_study : bool
        Whether ``reactionless compare`` (the singularity-robust laws' study) runs it.
    """

    cls: type
    settings: tuple[str, ...]
    code: int | None
    summary: str
    singularity_study: bool = True

    @property
    def name(self) -> str:
        return self.cls.name


#: The built-in laws, in the order of the robust-laws comparison's rows.
LAWS: dict[str, Law] = {law.name: law for law in (
    Law(TaskPriorityRNS, (), 0, "the paper's eq. 13: reaction null-space, then the tip task"),
    Law(singular.DampedRNS, ("sigma0", "lambda_max"), 2, "eq. 13 with a variable-damping inverse of J~_m"),
    Law(singular.SingularityRobustTP, ("sigma0", "lambda_max"), 3,
        "singularity-robust task priority (Chiaverini 1997)"),
    Law(singular.GradientRNS, ("sigma0", "lambda_max", "k_w"), 4, "dls plus a climb of w's gradient"),
    Law(NoReactionless, (), 1, "the baseline: the tip task alone, no reactionless constraint"),
    Law(GripQP, ("hold_axis", "margin", "mu", "horizon", "rate_fraction", "joint_clearance", "solver"), 5,
        "reaction-bounded QP: the tip task within the grip's holding limits (strict axes optional)",
        singularity_study=False),
)}

#: The laws' names (the CLI's ``--controller`` choices).
NAMES: tuple[str, ...] = tuple(LAWS)


def get(name: str) -> Law:
    """The registered law ``name``, or a :class:`ConfigError` listing the built-in ones."""
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"controller: unknown controller {name!r} (available: {', '.join(NAMES)})") from None


def make(name: str, *, K, feedforward: bool = False, **params) -> Controller:
    """The law ``name`` with gains ``K`` (diagonal or matrix) and its own settings.

    ``params`` not None override the law's defaults; those the law does not
    have are ignored (a configuration carries every law's settings).
    """
    law = get(name)
    own = {k: params[k] for k in law.settings if params.get(k) is not None}
    return law.cls(K=K, feedforward=feedforward, **own)


def law_of(controller) -> Law | None:
    """The registered law whose class is exactly ``controller``'s, or None (a user's own law)."""
    law = LAWS.get(getattr(type(controller), "name", None))
    return law if law is not None and type(controller) is law.cls else None


def code(controller) -> int | None:
    """The compiled engine's code for ``controller``; None: a user's own law or one the compiled engine lacks
    (the reference loop runs it)."""
    law = law_of(controller)
    return None if law is None else law.code


def runs_compiled(controller) -> bool:
    """Whether the compiled engine runs ``controller`` (a built-in law with a code, exactly; not a subclass;
    and not one whose ``compiled`` attribute is False)."""
    return code(controller) is not None and bool(getattr(controller, "compiled", True))
