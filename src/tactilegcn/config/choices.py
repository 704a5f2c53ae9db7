"""The configuration's choice fields: the names each allows, and what implements each name.

Five fields of ``train`` pick an implementation by name: ``scaling``, ``augment``, ``cv``,
``lr_schedule`` and ``init``. Each is one :class:`Choices` registry. The implementation of a name
registers itself where it is written, with a decorator::

    @SCALINGS.register("zscore")        # tactilegcn/training/scaling.py
    class ZScore(ScalingMethod): ...

and the code that uses a choice looks it up (``SCALINGS.get(name)``) instead of an ``if`` chain.

Why the names are also listed here: the checks of a configuration (:mod:`.views`,
:mod:`.checks`) run before anything trains, on paths that must not import torch (``train.py``
checks its command line before Hydra starts), and the wings import only downward, so this
floor cannot import the training code to ask what it registered. So each registry starts with
the names of the built-in implementations (``builtin``), and a name registered on top (an
extension's, imported before its config is read, as a test does) is allowed as well. One test
(``tests/test_choices.py``) imports the implementing modules and asserts that the built-in names
and the registered implementations are the same, so the two lists cannot drift; adding a
built-in scaling is its class in :mod:`tactilegcn.training.scaling` and its name here.

Each registry is a sequence of its allowed names (``name in SCALINGS``, ``", ".join(SCALINGS)``),
read when a check runs, so every check sees what is registered by then.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from tactilegcn.errors import ConfigError

T = TypeVar("T")


class Choices(Sequence[str]):
    """The names of one choice field and the implementation registered under each.

    Args:
        field: the configuration key (``train.scaling``), named in every error.
        builtin: the names of the project's own implementations, in the order errors list them.
        module: the module that implements (and registers) the built-in names.
    """

    def __init__(self, field: str, builtin: Sequence[str], module: str) -> None:
        self.field = field
        self.builtin = tuple(builtin)
        self.module = module
        self.implementations: dict[str, Any] = {}

    def names(self) -> tuple[str, ...]:
        """The allowed names: the built-in ones, then any other registered name."""
        return self.builtin + tuple(n for n in self.implementations if n not in self.builtin)

    def __getitem__(self, index: Any) -> Any:  # an int gives a name, a slice a tuple of them
        return self.names()[index]

    def __len__(self) -> int:
        return len(self.names())

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __contains__(self, name: object) -> bool:
        return name in self.names()

    def __repr__(self) -> str:
        return f"Choices({self.field!r}, {self.names()})"

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: the class or function it wraps implements ``name`` (returned unchanged).

        Raises:
            ValueError: ``name`` already has another implementation.
        """

        def add(impl: T) -> T:
            known = self.implementations.get(name)
            if known is not None and _qualified(known) != _qualified(impl):
                raise ValueError(f"{self.field}={name!r} is implemented twice: {_qualified(known)}")
            self.implementations[name] = impl
            return impl

        return add

    def check(self, value: Any, where: str | None = None) -> str:
        """``value`` if it is an allowed name, else a :class:`ConfigError` naming ``where``
        (the field by default), the allowed names and the value."""
        if not isinstance(value, str) or value not in self:
            raise ConfigError(
                f"{where or self.field}: expected one of {', '.join(self)}, got {value!r}"
            )
        return value

    def get(self, name: str) -> Any:
        """The implementation of ``name``.

        Raises:
            ConfigError: ``name`` is not allowed, or allowed but has no implementation (a
                built-in name whose module lacks it: ``tests/test_choices.py`` fails first).
        """
        self.check(name)
        if name not in self.implementations:
            raise ConfigError(f"{self.field}={name!r} has no implementation in {self.module}")
        return self.implementations[name]


def _qualified(impl: Any) -> str:
    return f"{getattr(impl, '__module__', '?')}.{getattr(impl, '__qualname__', repr(impl))}"


# per_grasp: each grasp per finger over its 24 electrodes; per_session: each recording session
# by its own unlabeled grasps (_robust: by their median and MAD, not mean and SD); then a z-score
# (minmax: the authors' per-finger min-max)
SCALINGS = Choices(
    "train.scaling",
    (
        "minmax",
        "zscore",
        "none",
        "per_grasp",
        "per_session",
        "per_session_grasp",
        "per_session_robust",
        "per_session_grasp_robust",
    ),
    "tactilegcn.training.scaling",
)
# none | noise: the authors' augmentation, uniform integer noise on the raw readings, each batch
# trained once clean and once noisy
AUGMENTS = Choices("train.augment", ("none", "noise"), "tactilegcn.training.augment")
CV_METHODS = Choices("train.cv", ("random", "grouped", "session"), "tactilegcn.training.folds")
LR_SCHEDULES = Choices("train.lr_schedule", ("constant", "cosine"), "tactilegcn.training.loop")
# glorot: PyG's GCNConv default, the authors'; kaiming: He uniform, variance 2 / fan_in (the heads
# always use torch.nn.Linear's default)
INITS = Choices("train.init", ("glorot", "kaiming"), "tactilegcn.models.stacked_gcn")
# unsupervised domain adaptation to a new session (its unlabeled readings): none, Deep CORAL,
# DANN, AdaBN and TENT (the last two for families with batch norm)
ADAPTATIONS = Choices(
    "pipeline.generalization.adaptation.methods",
    ("none", "coral", "dann", "adabn", "tent"),
    "tactilegcn.training.adaptation",
)
#: Every registry, by the configuration key it checks.
CHOICES = {c.field: c for c in (SCALINGS, AUGMENTS, CV_METHODS, LR_SCHEDULES, INITS, ADAPTATIONS)}
