"""Fault isolation by structured residuals, model invalidation, and flags in the model store.

Each candidate fault has a *signature*: the set of residuals it can reach (Gertler
1998, Ch. 4, structured residuals). A fault inside unit i reaches only unit i's
residuals; a fault in the sensor of signal s reaches every residual whose unit reads
or outputs s. After an alarm, each residual's evidence is the chi-square excess z-score of
its whitened energy over the diagnosis window, ``x_j = (E_j - n) / sqrt(2 n)``, mapped
to a degree of firing ``zeta_j = clip((x_j - z_low) / (z_high - z_low), 0, 1)``;
a candidate's score is the fuzzy Hamming agreement of ``zeta`` with its signature,
``1 - mean_j |zeta_j - [j in signature]|``. Candidates with equal signatures (e.g. a
unit and the sensor only that unit reads) are not isolable from each other and get
equal scores; the listing says so by ``ties``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from plantwise.detect.residuals import ResidualGenerator
from plantwise.errors import ModelError, StoreError

__all__ = ["Candidate", "Diagnosis", "Isolator", "candidates", "isolation_scores", "flag_suspect", "is_suspect"]

SUSPECT_PREFIX = "SUSPECT:"


@dataclass(frozen=True)
class Candidate:
    """A fault hypothesis: ``kind`` ``"unit"`` (its dynamics or actuators) or ``"sensor"``.

    Attributes
    ----------
    kind : {"unit", "sensor"}
        A fault inside a unit (its dynamics or actuators) or in a sensor.
    name : str
        Unit name, or measured signal name (``"feed"``, ``"tank1.level"``).
    signature : frozenset of int
        Positions (in the generator's residual order) of the residuals the
        fault can reach (Gertler 1998, Ch. 4, structured residuals).
    label : str
        ``"kind:name"``, the key of the candidate in :class:`Diagnosis` scores.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault detection and isolation).
    """

    kind: str
    name: str
    signature: frozenset[int]

    @property
    def label(self) -> str:
        """``"kind:name"``, e.g. ``"unit:boiler2"``."""
        return f"{self.kind}:{self.name}"


@dataclass(frozen=True)
class Diagnosis:
    """Isolation after an alarm.

    Attributes
    ----------
    alarm_index : int
        Sample of the first alarm of the episode.
    window : tuple of int
        Samples ``[start, stop)`` the evidence was taken from.
    scores : dict of str to float
        Candidate label (``"unit:boiler2"``, ``"sensor:header.p"``) to score in [0, 1], best first.
    evidence : dict of str to float
        Residual name to its chi-square excess z-score over the window.
    best : str
        Label of the best candidate.
    ties : tuple of str
        Candidates with the best score (not isolable from ``best``).
    signal : str
        The residual with the largest evidence inside the best candidate's signature.
    invalidated : tuple of str
        Units whose residual is inconsistent with their model's own predicted
        uncertainty and which are the best candidate: re-identify them.
    """

    alarm_index: int
    window: tuple[int, int]
    scores: dict[str, float]
    evidence: dict[str, float]
    best: str
    ties: tuple[str, ...]
    signal: str
    invalidated: tuple[str, ...] = field(default=())


def candidates(generator: ResidualGenerator) -> list[Candidate]:
    """Unit and sensor fault hypotheses with their signatures over the unit residuals.

    The plant-wide innovations (group ``"plant"``) depend on every sensor and unit
    and carry no isolating information, so they are left out of the signatures.

    Parameters
    ----------
    generator : ResidualGenerator
        From :func:`~plantwise.detect.unit_residuals` (possibly stacked with
        :func:`~plantwise.detect.plant_innovations`).

    Returns
    -------
    list of Candidate
        One ``"unit"`` candidate per unit group, in group order, then one
        ``"sensor"`` candidate per measured signal that reaches a unit residual,
        in the generator's signal order.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault isolation). Structured residuals:
    Gertler (1998), Ch. 4. A unit's signature is its own residuals; a sensor's
    is every residual whose unit reads or outputs that signal.

    Examples
    --------
    >>> from plantwise.models import StateSpace
    >>> from plantwise.plant import Plant
    >>> from plantwise.detect import unit_residuals
    >>> tank = StateSpace([[0.9]], [[0.1]], [[1.0]], input_names=["inflow"], output_names=["level"])
    >>> plant = Plant("tanks", Ts=1.0)
    >>> plant.add_input("feed")
    >>> plant.add_submodel("tank1", tank)
    >>> plant.add_submodel("tank2", tank)
    >>> plant.connect("tank1.inflow", "feed")
    >>> plant.connect("tank2.inflow", "tank1.level")
    >>> generator = unit_residuals(plant, {"feed": 0.01, "tank1.level": 0.01, "tank2.level": 0.01})
    >>> [(c.label, sorted(c.signature)) for c in candidates(generator)]  # doctest: +NORMALIZE_WHITESPACE
    [('unit:tank1', [0]), ('unit:tank2', [1]), ('sensor:feed', [0]),
     ('sensor:tank1.level', [0, 1]), ('sensor:tank2.level', [1])]
    """
    units = [g for g in generator.groups if g != "plant"]
    index = {g: k for k, g in enumerate(generator.groups)}
    local = [j for j in range(generator.n_residuals) if generator.groups[generator.group_index[j]] != "plant"]
    out = [Candidate("unit", g, frozenset(j for j in local if generator.group_index[j] == index[g])) for g in units]
    for s in generator.signals:
        sig = frozenset(j for j in local if s in generator.sources[j])
        if sig:
            out.append(Candidate("sensor", s, sig))
    return out


class Isolator:
    """Candidates of a generator and their signature matrix, built once; :meth:`scores` per window.

    A residual whose excess z-score is below ``z_low`` counts as silent (3.5 is about
    the 1e-3 tail of the chi-square excess for 60 samples), above ``z_high`` as fired,
    linearly in between.

    Parameters
    ----------
    generator : ResidualGenerator
        The residual generator whose candidates are scored (:func:`candidates`).
    z_low, z_high : float
        Excess z-scores at which a residual's degree of firing starts to rise
        from 0 and reaches 1.

    Attributes
    ----------
    candidates : list of Candidate
        The fault hypotheses, in :func:`candidates` order.
    local : ndarray of int
        Residual positions that appear in some signature (the unit residuals).
    signatures : ndarray, shape (n_candidates, local.size)
        0/1 signature matrix over ``local``.

    Raises
    ------
    ModelError
        Unless ``0 <= z_low < z_high``.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault isolation). Structured residuals with
    fuzzy evaluation of their firing (Gertler 1998, Ch. 4; the module notes give
    the score).
    """

    def __init__(self, generator: ResidualGenerator, z_low: float = 3.5, z_high: float = 7.0) -> None:
        if not (0 <= z_low < z_high):
            raise ModelError(f"need 0 <= z_low < z_high; got z_low={z_low!r}, z_high={z_high!r}.")
        self.generator = generator
        self.z_low, self.z_high = float(z_low), float(z_high)
        self.candidates = candidates(generator)
        self.local = np.array(sorted(set().union(*(c.signature for c in self.candidates))), dtype=int)
        position = {j: k for k, j in enumerate(self.local)}
        self.signatures = np.zeros((len(self.candidates), self.local.size))
        for i, c in enumerate(self.candidates):
            self.signatures[i, [position[j] for j in c.signature]] = 1.0

    def scores(self, z: np.ndarray) -> tuple[dict[str, float], dict[str, float]]:
        """``(scores, evidence)`` from whitened residuals ``z`` (n, n_r), scores best first.

        Parameters
        ----------
        z : ndarray, shape (n, n_residuals)
            Whitened residuals of the diagnosis window, in the generator's order.

        Returns
        -------
        scores : dict of str to float
            Candidate label to score in [0, 1], best first (stable order on ties).
        evidence : dict of str to float
            Residual name to its chi-square excess z-score ``(E_j - n) / sqrt(2 n)``.
        """
        n = z.shape[0]
        excess = (np.sum(z * z, axis=0) - n) / np.sqrt(2.0 * n)
        zeta = np.clip((excess[self.local] - self.z_low) / (self.z_high - self.z_low), 0.0, 1.0)
        M = self.signatures
        mismatch = M @ (1.0 - zeta) + (1.0 - M) @ zeta
        values = 1.0 - mismatch / max(self.local.size, 1)
        order = np.argsort(-values, kind="stable")
        scores = {self.candidates[i].label: float(values[i]) for i in order}
        names = self.generator.residuals
        evidence = {names[j]: float(excess[j]) for j in range(len(names))}
        return scores, evidence


def isolation_scores(
    z: np.ndarray, generator: ResidualGenerator, z_low: float = 3.5, z_high: float = 7.0
) -> tuple[dict[str, float], dict[str, float]]:
    """Scores of every candidate from whitened residuals ``z`` (n, n_r) of a diagnosis window.

    One-off form of :class:`Isolator`; returns ``(scores, evidence)``, scores best first.

    Parameters
    ----------
    z : ndarray, shape (n, n_residuals)
        Whitened residuals over the diagnosis window, in the generator's order.
    generator : ResidualGenerator
        The generator that produced them.
    z_low, z_high : float
        Excess z-scores between which a residual's degree of firing rises from
        0 to 1.

    Returns
    -------
    scores : dict of str to float
        Candidate label (``"unit:tank2"``, ``"sensor:feed"``) to score in [0, 1],
        best first.
    evidence : dict of str to float
        Residual name to its chi-square excess z-score over the window.

    Raises
    ------
    ModelError
        Unless ``0 <= z_low < z_high``.

    Notes
    -----
    Seed Sec. 1, subtask T3.1.4 (fault isolation); Gertler (1998), Ch. 4.
    Candidates with equal signatures get equal scores (not isolable).

    Examples
    --------
    >>> import numpy as np
    >>> from plantwise.models import StateSpace
    >>> from plantwise.plant import Plant
    >>> from plantwise.detect import unit_residuals
    >>> tank = StateSpace([[0.9]], [[0.1]], [[1.0]], input_names=["inflow"], output_names=["level"])
    >>> plant = Plant("tanks", Ts=1.0)
    >>> plant.add_input("feed")
    >>> plant.add_submodel("tank1", tank)
    >>> plant.add_submodel("tank2", tank)
    >>> plant.connect("tank1.inflow", "feed")
    >>> plant.connect("tank2.inflow", "tank1.level")
    >>> generator = unit_residuals(plant, {"feed": 0.01, "tank1.level": 0.01, "tank2.level": 0.01})
    >>> z = np.random.default_rng(0).standard_normal((40, 2))
    >>> z[:, 1] += 3.0  # only tank2's residual fires
    >>> scores, evidence = isolation_scores(z, generator)
    >>> list(scores)[:2], scores["unit:tank2"]
    (['unit:tank2', 'sensor:tank2.level'], 1.0)
    """
    return Isolator(generator, z_low, z_high).scores(z)


def inconsistent_groups(
    r_model_white: np.ndarray, generator: ResidualGenerator, level: float = 1e-3
) -> list[str]:
    """Groups whose residual energy over the window exceeds the chi-square bound of their own model.

    ``r_model_white`` is whitened with the model-predicted covariance (not a
    calibrated one): the test is whether the data are consistent with the model's
    own uncertainty (model invalidation, Smith & Doyle 1992 in spirit).
    """
    n = r_model_white.shape[0]
    G = len(generator.groups)
    energy = np.bincount(generator.group_index, weights=np.sum(r_model_white ** 2, axis=0), minlength=G)
    dims = np.bincount(generator.group_index, minlength=G)
    sizes, which = np.unique(dims, return_inverse=True)
    bound = stats.chi2.isf(level, n * sizes)[which]
    return [name for name, e, b in zip(generator.groups, energy, bound) if e > b]


def flag_suspect(store: object, name: str, reason: str) -> int:
    """Mark the stored model ``name`` as suspect; returns the marker version.

    The store has no status field, so the marker is a new version holding the same
    model (the active one, else the latest) with the note ``"SUSPECT: <reason>"``; the
    active tag is left where it was, so :meth:`ModelStore.get` returns what it did.

    Parameters
    ----------
    store : ModelStore
        The model store (:class:`plantwise.store.ModelStore`, or any object with
        its ``get`` and ``put``).
    name : str
        Stored model name, e.g. the unit a diagnosis invalidated.
    reason : str
        Why the model is suspect; non-empty, it goes into the version note.

    Returns
    -------
    int
        Version number of the marker.

    Raises
    ------
    StoreError
        ``name`` is not in the store, or ``reason`` is empty.

    Notes
    -----
    Seed Sec. 1, subtasks T3.1.1 (self-maintaining models) and T3.1.4 (fault
    detection): a unit whose residual contradicts its own model's uncertainty
    (model invalidation, :attr:`Diagnosis.invalidated`) is flagged for
    re-identification.

    Examples
    --------
    >>> from plantwise.models import ARX
    >>> from plantwise.store import ModelStore
    >>> store = ModelStore("sqlite://")
    >>> store.put("tank2", ARX(a=[1, -0.9], b=[[0.1]]))
    1
    >>> flag_suspect(store, "tank2", "residual inconsistent with the model")
    2
    >>> is_suspect(store, "tank2")
    True
    """
    model = store.get(name)
    if not isinstance(reason, str) or not reason:
        raise StoreError("give the reason for flagging a model as suspect, e.g. 'residual inconsistent'.")
    return int(store.put(name, model, note=f"{SUSPECT_PREFIX} {reason}"))


def is_suspect(store: object, name: str) -> bool:
    """Whether the latest version of ``name`` is a suspect marker (:func:`flag_suspect`).

    Parameters
    ----------
    store : ModelStore
        The model store (or any object with its ``versions``).
    name : str
        Stored model name.

    Returns
    -------
    bool
        True when the newest version's note starts with ``"SUSPECT:"``; storing
        a re-identified model clears it.

    Raises
    ------
    StoreError
        ``name`` is not in the store.

    Notes
    -----
    Seed Sec. 1, subtasks T3.1.1 and T3.1.4; see :func:`flag_suspect`.
    """
    versions = store.versions(name)
    return bool(versions) and versions[-1].note.startswith(SUSPECT_PREFIX)
