"""A plant: named submodels plus a static interconnection by signal names (seed Sec. 2.1).

The plant keeps the model current as its structure changes: units are added,
removed, replaced by re-identified models, switched off and on. Every change
is validated on a copy and applied only when the result is consistent, so a
failed change leaves the plant as it was.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from plantwise.errors import DataError, ModelError, StructureError
from plantwise.models import PolynomialModel, StateSpace
from plantwise.plant.assembly import Block, Interconnection, assemble
from plantwise.plant.expressions import Term, format_terms, is_pattern, parse_terms, resolve
from plantwise.validation import check_sample_time

__all__ = ["Plant", "Submodel"]

_NAME = re.compile(r"^[A-Za-z_]\w*$", re.ASCII)


@dataclass(frozen=True)
class Submodel:
    """One unit of a plant: its model (None until identified), signal names and on/off state.

    ``polynomial`` keeps the polynomial model (with its parameter covariance) a unit was
    given as, for uncertainty propagation (:func:`plantwise.combine.propagate`).

    Attributes
    ----------
    name : str
        Unit name; its signals are ``name.<input>`` and ``name.<output>``.
    model : StateSpace or None
        The unit's model M_i (seed Sec. 2.1), None for a declared unit that
        is not identified yet.
    inputs, outputs : tuple of str
        Local signal names (the model's input and output names).
    active : bool
        Whether the unit is switched on (its states are in the global model).
    polynomial : PolynomialModel or None
        The polynomial model the unit was added as, if any.
    identified : bool
        Whether ``model`` is set.

    Examples
    --------
    >>> plant = Plant("tanks", Ts=1.0)
    >>> plant.declare_submodel("tank", ["inflow"], ["level"])
    >>> unit = plant["tank"]
    >>> unit.identified, unit.signal("level")
    (False, 'tank.level')
    """

    name: str
    model: StateSpace | None
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    active: bool = True
    polynomial: PolynomialModel | None = None

    @property
    def identified(self) -> bool:
        """Whether the unit has a model."""
        return self.model is not None

    def signal(self, local: str) -> str:
        """The plant-wide name ``unit.local`` of one of the unit's signals.

        Parameters
        ----------
        local : str
            Local input or output name (not checked).

        Returns
        -------
        str
            ``f"{name}.{local}"``.
        """
        return f"{self.name}.{local}"


def _check_unit_name(name: str, what: str = "submodel name") -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise StructureError(
            f"{what} {name!r} is not valid: use ASCII letters, digits and '_', starting with a "
            "letter or '_' (a '.' separates a unit from its signals)."
        )
    return name


def _check_external_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise StructureError(
            f"{what} {name!r} is not valid: external signals are plain names of ASCII letters, digits and '_', "
            "starting with a letter or '_' (no '.', which separates a unit from its signals)."
        )
    return name


class Plant:
    """Named submodels and connections between named signals.

    Parameters
    ----------
    name : str, optional
        Plant name.
    Ts : float or None
        Common sample time of the submodels (None: continuous time).

    Notes
    -----
    Signals are named ``unit.signal`` for submodel inputs and outputs and by
    plain names for external inputs ``w`` and outputs ``z``. A connection
    defines a submodel input or an external output as a weighted sum of
    external inputs and submodel outputs (:mod:`plantwise.plant.expressions`).
    :meth:`global_model` assembles the plant-wide model with the LFT formulas of
    seed Sec. 2.1, in sparse arithmetic.

    Examples
    --------
    >>> from plantwise.models import StateSpace
    >>> from plantwise.plant import Plant
    >>> tank = StateSpace([[0.9]], [[0.1]], [[1.0]], input_names=["inflow"], output_names=["level"])
    >>> plant = Plant("two tanks")
    >>> plant.add_input("feed")
    >>> plant.add_submodel("tank1", tank)
    >>> plant.add_submodel("tank2", tank)
    >>> plant.connect("tank1.inflow", "feed")
    >>> plant.connect("tank2.inflow", "0.5*tank1.level")
    >>> plant.add_output("level2", "tank2.level")
    >>> plant.global_model().state_names
    ('tank1.x0', 'tank2.x0')
    """

    def __init__(self, name: str | None = None, Ts: float | None = 1.0) -> None:
        self.name = name
        try:
            self._Ts = check_sample_time(Ts, allow_continuous=True)
        except DataError as exc:
            raise ModelError(str(exc)) from None
        self._units: dict[str, Submodel] = {}
        self._inputs: tuple[str, ...] = ()
        self._outputs: dict[str, tuple[Term, ...]] = {}
        self._connections: dict[str, tuple[Term, ...]] = {}
        self._cache: tuple[tuple[str, ...], frozenset[str], frozenset[str]] | None = None

    # ---------------------------------------------------------------- queries
    @property
    def Ts(self) -> float | None:
        return self._Ts

    @property
    def submodels(self) -> dict[str, Submodel]:
        """Submodels by name, in insertion order (a copy)."""
        return dict(self._units)

    def __getitem__(self, name: str) -> Submodel:
        try:
            return self._units[name]
        except KeyError:
            raise StructureError(f"no submodel {name!r}; the plant has {list(self._units)}.") from None

    def __contains__(self, name: object) -> bool:
        return name in self._units

    @property
    def inputs(self) -> tuple[str, ...]:
        """External input names w."""
        return self._inputs

    @property
    def outputs(self) -> dict[str, tuple[Term, ...]]:
        """External outputs z and their defining terms."""
        return dict(self._outputs)

    @property
    def connections(self) -> dict[str, tuple[Term, ...]]:
        """Submodel inputs and their defining terms."""
        return dict(self._connections)

    @property
    def active_submodels(self) -> tuple[str, ...]:
        return tuple(n for n, u in self._units.items() if u.active)

    @property
    def n_states(self) -> int:
        """States of the global model (the active submodels' and their delay registers), without assembling it."""
        return sum(self._units[n].model.n_states + int(self._units[n].model.input_delay.sum()
                                                      + self._units[n].model.output_delay.sum())
                   for n in self.active_submodels)

    def sources(self, active_only: bool = False) -> tuple[str, ...]:
        """Names a connection can read: external inputs and submodel outputs.

        Parameters
        ----------
        active_only : bool
            Leave out the outputs of switched-off units.

        Returns
        -------
        tuple of str
            External inputs w, then ``unit.output`` per unit in insertion order
            (the columns of L, seed Sec. 2.1).
        """
        outs = [u.signal(o) for u in self._units.values() if u.active or not active_only for o in u.outputs]
        return self._inputs + tuple(outs)

    def targets(self) -> tuple[str, ...]:
        """Names a connection can define: submodel inputs and external outputs."""
        ins = [u.signal(i) for u in self._units.values() for i in u.inputs]
        return tuple(ins) + tuple(self._outputs)

    def __repr__(self) -> str:
        active = len(self.active_submodels)
        return (
            f"Plant({self.name!r}, {len(self._units)} submodels ({active} on), inputs={list(self._inputs)}, "
            f"outputs={list(self._outputs)}, Ts={self._Ts})"
        )

    # -------------------------------------------------------------- changes
    # Each change checks what it touches before it mutates anything, so a
    # failed change leaves the plant as it was; checks cost O(change), not
    # O(plant), so building a plant of 10,000 units stays linear.
    def _signal_sets(self) -> tuple[tuple[str, ...], frozenset[str], frozenset[str]]:
        """(sources in order, sources as a set, submodel inputs), cached until the units or inputs change."""
        if self._cache is None:
            listed = self.sources()
            unit_inputs = frozenset(u.signal(i) for u in self._units.values() for i in u.inputs)
            self._cache = (listed, frozenset(listed), unit_inputs)
        return self._cache

    def _set_units(self, units: dict[str, Submodel]) -> None:
        self._units = units
        self._cache = None

    def _check_new_name(self, name: str) -> None:
        if name in self._units:
            raise StructureError(f"submodel {name!r} exists; use replace_submodel to change its model.")
        if name in self._inputs or name in self._outputs:
            raise StructureError(f"{name!r} is already an external signal name; choose another submodel name.")

    def _adopt(self, name: str, model: StateSpace | PolynomialModel) -> StateSpace:
        if isinstance(model, PolynomialModel):
            model = model.to_statespace()
        if not isinstance(model, StateSpace):
            raise ModelError(
                f"submodel {name!r} must be a StateSpace or a polynomial model; got {type(model).__name__}."
            )
        if model.n_states == 0 and model.Ts != self._Ts:
            model = StateSpace.static(model.D, self._Ts, model.input_names, model.output_names, model.name)
        if (model.Ts is None) != (self._Ts is None) or (
            model.Ts is not None and not np.isclose(model.Ts, self._Ts, rtol=1e-9, atol=0)
        ):
            raise ModelError(
                f"submodel {name!r} has Ts={model.Ts}, but the plant has Ts={self._Ts}; "
                "resample or discretize the model first (StateSpace.discretize)."
            )
        return model

    def add_input(self, *names: str) -> None:
        """Declare external inputs w.

        Parameters
        ----------
        *names : str
            Plain signal names (letters, digits, ``_``; no ``.``).

        Raises
        ------
        StructureError
            A name is invalid, repeated, already an input, or used by a
            submodel or an external output.
        """
        new = tuple(_check_external_name(n, "input name") for n in names)
        dup = sorted(set(new) & set(self._inputs)) or sorted({n for n in new if new.count(n) > 1})
        if dup:
            raise StructureError(f"external inputs {dup} are already declared.")
        clash = sorted(set(new) & (set(self._units) | set(self._outputs)))
        if clash:
            raise StructureError(f"names {clash} are already used by submodels or external outputs.")
        self._inputs += new
        self._cache = None

    def remove_input(self, name: str) -> None:
        """Remove an external input; connections reading it lose that term.

        Parameters
        ----------
        name : str
            The external input.

        Raises
        ------
        StructureError
            No such external input.
        """
        if name not in self._inputs:
            raise StructureError(f"no external input {name!r}; inputs are {list(self._inputs)}.")
        self._drop_sources(lambda src: src == name)
        self._inputs = tuple(n for n in self._inputs if n != name)
        self._cache = None

    def add_output(self, name: str, expression: str | Mapping[str, float] | Iterable[Term]) -> None:
        """Define an external output z as a weighted sum of sources (``"0"`` or ``()``: zero).

        Parameters
        ----------
        name : str
            Plain name of the output (no ``.``).
        expression : str, mapping of str to float, or iterable of Term
            The sources and gains, as :func:`~plantwise.plant.parse_terms` reads
            them, e.g. ``"header.p"`` or ``"sum(boiler*.SF)"``.

        Raises
        ------
        StructureError
            The name is invalid or taken, the expression does not parse, or it
            reads an unknown source or a pattern matching nothing.
        """
        _check_external_name(name, "output name")
        if name in self._outputs:
            raise StructureError(f"external output {name!r} is already defined; remove_output it first.")
        if name in self._inputs or name in self._units:
            raise StructureError(f"{name!r} is already used by an external input or a submodel.")
        zero = expression == "0" or (not isinstance(expression, str) and len(tuple(expression)) == 0)
        self._outputs[name] = () if zero else self._parse_for(name, expression)

    def remove_output(self, name: str) -> None:
        """Remove an external output.

        Parameters
        ----------
        name : str
            The external output.

        Raises
        ------
        StructureError
            No such external output.
        """
        if name not in self._outputs:
            raise StructureError(f"no external output {name!r}; outputs are {list(self._outputs)}.")
        del self._outputs[name]

    def add_submodel(self, name: str, model: StateSpace | PolynomialModel, active: bool = True) -> None:
        """Add a unit; its signals are ``name.<input>`` and ``name.<output>`` from the model's names.

        Parameters
        ----------
        name : str
            Unit name (letters, digits, ``_``; no ``.``).
        model : StateSpace or PolynomialModel
            The unit's model with the plant's sample time; a polynomial model is
            realized as a StateSpace and also kept (:attr:`Submodel.polynomial`).
            A static model (no states) takes the plant's sample time.
        active : bool
            Whether the unit starts switched on.

        Raises
        ------
        StructureError
            The name is invalid or already used.
        ModelError
            ``model`` is of another type or has another sample time.
        """
        _check_unit_name(name)
        self._check_new_name(name)
        polynomial = model if isinstance(model, PolynomialModel) else None
        model = self._adopt(name, model)
        self._units[name] = Submodel(name, model, model.input_names, model.output_names, bool(active), polynomial)
        self._cache = None

    def declare_submodel(self, name: str, inputs: Sequence[str], outputs: Sequence[str], active: bool = True) -> None:
        """Add a unit that is not identified yet: its signals, without a model.

        Parameters
        ----------
        name : str
            Unit name.
        inputs, outputs : sequence of str
            Local signal names, without repeats.
        active : bool
            Whether the unit starts switched on (an active declared unit blocks
            :meth:`global_model` until it is identified).

        Raises
        ------
        StructureError
            The name is invalid or already used, or a signal name repeats.
        """
        _check_unit_name(name)
        self._check_new_name(name)
        ins, outs = tuple(str(s) for s in inputs), tuple(str(s) for s in outputs)
        for group, what in ((ins, "inputs"), (outs, "outputs")):
            if len(set(group)) != len(group):
                raise StructureError(f"submodel {name!r} has duplicate {what} {list(group)}.")
        self._units[name] = Submodel(name, None, ins, outs, bool(active))
        self._cache = None

    def replace_submodel(self, name: str, model: StateSpace | PolynomialModel) -> None:
        """Replace a unit's model (e.g. re-identified); input and output names must stay the same.

        Parameters
        ----------
        name : str
            An existing unit (declared or identified).
        model : StateSpace or PolynomialModel
            The new model, with the unit's input and output names in the same
            order and the plant's sample time.

        Raises
        ------
        StructureError
            No such unit, or the model's signal names differ from the unit's.
        ModelError
            ``model`` is of another type or has another sample time.
        """
        old = self[name]
        polynomial = model if isinstance(model, PolynomialModel) else None
        model = self._adopt(name, model)
        if model.input_names != old.inputs or model.output_names != old.outputs:
            raise StructureError(
                f"the new model of {name!r} has inputs {list(model.input_names)} and outputs "
                f"{list(model.output_names)}; the plant connects {list(old.inputs)} and {list(old.outputs)}. "
                "Rename the model's signals (model.with_names) to match."
            )
        self._units[name] = replace(old, model=model, polynomial=polynomial)

    def remove_submodel(self, name: str) -> None:
        """Remove a unit and every connection term that reads or feeds it by name.

        Parameters
        ----------
        name : str
            The unit. Patterns (``sum(boiler*.SF)``) stay and simply match one
            unit fewer.

        Raises
        ------
        StructureError
            No such unit.
        """
        self[name]
        prefix = f"{name}."
        self._drop_sources(lambda src: src.startswith(prefix) and not is_pattern(src))
        self._connections = {k: v for k, v in self._connections.items() if not k.startswith(prefix)}
        self._set_units({k: v for k, v in self._units.items() if k != name})

    def rename_submodel(self, old: str, new: str) -> None:
        """Rename a unit; connections naming it follow (patterns are left as written).

        Parameters
        ----------
        old : str
            The unit's current name.
        new : str
            Its new name, not used by another unit or external signal.

        Raises
        ------
        StructureError
            No unit ``old``, or ``new`` is invalid or taken.
        """
        unit = self[old]
        _check_unit_name(new)
        self._check_new_name(new)

        def rename(sig: str) -> str:
            return new + sig[len(old):] if sig.startswith(old + ".") else sig

        def rename_terms(terms: tuple[Term, ...]) -> tuple[Term, ...]:
            return tuple(t if t.is_pattern else Term(rename(t.source), t.gain) for t in terms)

        self._connections = {rename(k): rename_terms(v) for k, v in self._connections.items()}
        self._outputs = {k: rename_terms(v) for k, v in self._outputs.items()}
        self._set_units({(new if k == old else k): (replace(unit, name=new) if k == old else v)
                         for k, v in self._units.items()})

    def switch_off(self, *names: str) -> None:
        """Switch units off: their states leave the global model, their outputs drop out of the sums.

        Parameters
        ----------
        *names : str
            Units to switch off (seed Sec. 2.7: on/off configurations of
            parallel units).

        Raises
        ------
        StructureError
            A name is not a unit; then no unit is switched.
        """
        self._set_active(names, False)

    def switch_on(self, *names: str) -> None:
        """Switch units back on.

        Parameters
        ----------
        *names : str
            Units to switch on.

        Raises
        ------
        StructureError
            A name is not a unit; then no unit is switched.
        """
        self._set_active(names, True)

    def _set_active(self, names: Sequence[str], active: bool) -> None:
        for n in names:
            self[n]
        for n in names:
            self._units[n] = replace(self._units[n], active=active)

    def connect(self, target: str, expression: str | Mapping[str, float] | Iterable[Term]) -> None:
        """Add terms to the definition of a submodel input (several calls sum up).

        Examples: ``connect("header.inflow", "boiler1.steam_flow")``,
        ``connect("header.net", "sum(boiler*.steam_flow) - demand")``.

        Parameters
        ----------
        target : str
            A submodel input ``unit.signal``.
        expression : str, mapping of str to float, or iterable of Term
            Sources (external inputs, submodel outputs, glob patterns) and gains,
            as :func:`~plantwise.plant.parse_terms` reads them.

        Raises
        ------
        StructureError
            ``target`` is not a submodel input, the expression does not parse,
            names an unknown source or a pattern matching nothing, or repeats a
            source the target already reads.

        Notes
        -----
        Each term is an entry of the row of L_uw or L_uy for ``target`` (seed
        Sec. 2.1).
        """
        listed, sources, unit_inputs = self._signal_sets()
        if target not in unit_inputs:
            raise StructureError(
                f"{target!r} is not an input of any submodel; inputs are {_short(sorted(unit_inputs))}."
            )
        terms = self._parse_for(target, expression)
        old = self._connections.get(target, ())
        if old:
            repeated = sorted(
                ({t.source for t in terms} & {t.source for t in old})
                | (set(resolve(terms, listed, sources)) & set(resolve(old, listed, sources)))
            )
            if repeated:
                raise StructureError(f"{target!r} already reads {repeated}; disconnect first to change the gain.")
        self._connections[target] = old + terms

    def disconnect(self, target: str, source: str | None = None) -> None:
        """Remove the whole definition of ``target``, or only the term reading ``source``.

        Parameters
        ----------
        target : str
            A connected submodel input.
        source : str, optional
            The source (name or pattern, as written) of the term to remove.

        Raises
        ------
        StructureError
            ``target`` is not connected, or does not read ``source``.
        """
        if target not in self._connections:
            raise StructureError(f"{target!r} is not connected; connected inputs are {_short(sorted(self._connections))}.")
        if source is None:
            del self._connections[target]
            return
        kept = tuple(t for t in self._connections[target] if t.source != source)
        if len(kept) == len(self._connections[target]):
            raise StructureError(f"{target!r} does not read {source!r}.")
        if kept:
            self._connections[target] = kept
        else:
            del self._connections[target]

    def _parse_for(self, target: str, expression: str | Mapping[str, float] | Iterable[Term]) -> tuple[Term, ...]:
        """Parse a connection and check that every name exists and every pattern matches."""
        terms = parse_terms(expression)
        listed, sources, _ = self._signal_sets()
        for term in terms:
            if term.is_pattern:
                if not resolve([term], listed, sources):
                    raise StructureError(
                        f"the pattern {term.source!r} in the connection of {target!r} matches no signal; "
                        f"known sources: {_short(sorted(sources))}."
                    )
            elif term.source not in sources:
                raise StructureError(
                    f"the connection of {target!r} reads {term.source!r}, which is neither an external "
                    f"input nor a submodel output. Known sources: {_short(sorted(sources))}."
                )
        return terms

    def _drop_sources(self, drop: Any) -> None:
        """Remove the terms whose source satisfies ``drop``; emptied inputs become unconnected."""
        def keep(terms: tuple[Term, ...]) -> tuple[Term, ...]:
            return tuple(t for t in terms if not drop(t.source))

        conns = {k: keep(v) for k, v in self._connections.items()}
        self._connections = {k: v for k, v in conns.items() if v}
        self._outputs = {k: keep(v) for k, v in self._outputs.items()}

    def copy(self) -> Plant:
        """An independent copy (submodel models are immutable and shared)."""
        other = Plant(self.name, self._Ts)
        other._units, other._inputs = dict(self._units), self._inputs
        other._outputs, other._connections = dict(self._outputs), dict(self._connections)
        other._cache = self._cache
        return other

    # -------------------------------------------------------------- assembly
    def unconnected_inputs(self) -> tuple[str, ...]:
        """Inputs of active submodels that no connection defines."""
        return tuple(
            u.signal(i) for u in self._units.values() if u.active for i in u.inputs
            if u.signal(i) not in self._connections
        )

    def interconnection(self, unconnected: str = "error") -> Interconnection:
        """The matrix L = [[L_zw, L_zy], [L_uw, L_uy]] of the active submodels, with signal names.

        Parameters
        ----------
        unconnected : {"error", "external"}
            What to do with active submodel inputs that no connection defines:
            raise StructureError, or treat each as an extra external input
            named ``unit.signal``.

        Returns
        -------
        Interconnection
            Sparse blocks L_zw, L_zy, L_uw, L_uy and the names of w, z, u, y.
            Patterns are resolved here against the active units' outputs.

        Raises
        ------
        StructureError
            ``unconnected`` is neither value, or (``"error"``) an active input
            is not connected.

        Notes
        -----
        Seed Sec. 2.1, ``[z; u] = L [w; y]``, built from the signal names.
        """
        if unconnected not in ("error", "external"):
            raise StructureError(f"unconnected must be 'error' or 'external'; got {unconnected!r}.")
        loose = self.unconnected_inputs()
        if loose and unconnected == "error":
            raise StructureError(
                f"submodel inputs {_short(list(loose))} are not connected; connect them, or pass "
                "unconnected='external' to treat them as external inputs."
            )
        active = [u for u in self._units.values() if u.active]
        w = self._inputs + (loose if unconnected == "external" else ())
        z = tuple(self._outputs)
        u_names = tuple(unit.signal(i) for unit in active for i in unit.inputs)
        y_names = tuple(unit.signal(o) for unit in active for o in unit.outputs)
        w_index = {n: k for k, n in enumerate(w)}
        y_index = {n: k for k, n in enumerate(y_names)}
        available = self._inputs + y_names
        known, patterns = set(available), {}

        def matrices(rows: Sequence[str], definitions: Mapping[str, tuple[Term, ...]]) -> tuple[sp.csr_array, sp.csr_array]:
            wr, wc, wv, yr, yc, yv = [], [], [], [], [], []
            for r, target in enumerate(rows):
                if target in loose and unconnected == "external":
                    wr.append(r), wc.append(w_index[target]), wv.append(1.0)
                    continue
                for source, gain in resolve(definitions.get(target, ()), available, known, patterns).items():
                    if source in w_index:
                        wr.append(r), wc.append(w_index[source]), wv.append(gain)
                    elif source in y_index:
                        yr.append(r), yc.append(y_index[source]), yv.append(gain)
            Lw = sp.csr_array((wv, (wr, wc)), shape=(len(rows), len(w)))
            Ly = sp.csr_array((yv, (yr, yc)), shape=(len(rows), len(y_names)))
            return Lw, Ly

        L_zw, L_zy = matrices(z, self._outputs)
        L_uw, L_uy = matrices(u_names, self._connections)
        return Interconnection(L_zw, L_zy, L_uw, L_uy, w, z, u_names, y_names)

    def global_model(self, unconnected: str = "error", sparse: bool | None = None,
                     interconnection: Interconnection | None = None) -> StateSpace:
        """The plant-wide StateSpace from external inputs w to external outputs z.

        Parameters
        ----------
        unconnected : {"error", "external"}
            See :meth:`interconnection`.
        sparse : bool, optional
            Return sparse A, B, C; by default sparse above 400 states.
        interconnection : Interconnection, optional
            The interconnection of this plant with more units on (e.g. all): restricted to
            the active units instead of resolving the connections again — for the many
            on/off configurations of one plant.

        Returns
        -------
        StateSpace
            States named ``unit.state``, inputs w, outputs z.

        Raises
        ------
        StructureError
            Unidentified or unconnected submodels.
        AlgebraicLoopError
            Direct feedthrough around a loop makes I - L_uy D_M singular; the
            message names the submodels on the loop.

        Notes
        -----
        Seed Sec. 2.1 with the factor G in D; :mod:`plantwise.plant.assembly`.
        Cost is proportional to the non-zeros of the submodels and of L, plus
        one sparse LU of the rows coupled by direct feedthrough.
        """
        blocks = self._blocks()
        if interconnection is None:
            conn = self.interconnection(unconnected)
        else:
            conn = interconnection.restricted([s for b in blocks for s in b.inputs],
                                              [s for b in blocks for s in b.outputs])
            if len(conn.u) != sum(len(b.inputs) for b in blocks) or len(conn.y) != sum(len(b.outputs) for b in blocks):
                raise StructureError("the interconnection given lacks signals of active units; pass the "
                                     "interconnection of this plant with at least these units on.")
        return assemble(blocks, conn, self._Ts, self.name, sparse)

    def _blocks(self) -> list[Block]:
        """The active units as blocks of the global model; StructureError if one has no model."""
        missing = [u.name for u in self._units.values() if u.active and u.model is None]
        if missing:
            raise StructureError(
                f"submodels {missing} have no model yet; identify them (replace_submodel) or switch them off."
            )
        return [Block(u.model, [u.signal(i) for i in u.inputs], [u.signal(o) for o in u.outputs],
                      [f"{u.name}.{s}" for s in u.model.state_names], u.name)
                for u in self._units.values() if u.active]

    def port_model(self, units: Sequence[str], sparse: bool | None = None) -> StateSpace:
        """The global model with the ports of ``units`` opened: an input added to each of their
        outputs and each of their inputs measured.

        With ``d`` added to the units' outputs wherever they are used and ``v`` the units'
        inputs, the model maps ``[w; d]`` to ``[z; v]``. Replacing the units' transfer
        function Delta by Delta + delta closes ``d = delta v`` around it (a linear fractional
        transformation): every on/off configuration or reduction of ``units`` follows from this
        one model and a small ``delta`` (seed Sec. 2.7, :mod:`plantwise.reduce.ports`).

        Parameters
        ----------
        units : sequence of str
            Active units.
        sparse : bool, optional
            As :meth:`global_model`.

        Returns
        -------
        StateSpace
            Inputs ``w`` then ``unit.output`` for each unit's outputs; outputs ``z`` then
            ``unit.input`` for each unit's inputs; the states of :meth:`global_model`.

        Raises
        ------
        StructureError
            A unit that does not exist or is off, a repeated unit, or what
            :meth:`global_model` raises.
        """
        inactive = [u for u in units if u not in self._units or not self._units[u].active]
        if inactive or len(set(units)) != len(units):
            raise StructureError(f"port_model needs distinct active units; got {list(units)!r}"
                                 + (f" ({inactive[:5]} are not active units)" if inactive else "") + ".")
        blocks = self._blocks()
        conn = self.interconnection()
        y_index = {n: k for k, n in enumerate(conn.y)}
        u_index = {n: k for k, n in enumerate(conn.u)}
        outs = [self._units[u].signal(o) for u in units for o in self._units[u].outputs]
        ins = [self._units[u].signal(i) for u in units for i in self._units[u].inputs]
        J = [y_index[s] for s in outs]
        rows = [u_index[s] for s in ins]
        wide = Interconnection(
            sp.csr_array(sp.block_array([[conn.L_zw, conn.L_zy[:, J]], [conn.L_uw[rows], conn.L_uy[rows][:, J]]])),
            sp.csr_array(sp.vstack([conn.L_zy, conn.L_uy[rows]])),
            sp.csr_array(sp.hstack([conn.L_uw, conn.L_uy[:, J]])),
            conn.L_uy, conn.w + tuple(outs), conn.z + tuple(ins), conn.u, conn.y,
        )
        return assemble(blocks, wide, self._Ts, self.name, sparse)

    def configurations(
        self, group: Sequence[str], include_empty: bool = False, **options: Any
    ) -> Iterator[tuple[tuple[str, ...], StateSpace]]:
        """Every on/off configuration of ``group`` with its global model.

        Yields ``(units_on, model)`` for each subset of ``group`` (the rest of the
        plant as it is), from all on to single units; the plant itself is not changed.
        ``options`` go to :meth:`global_model`.

        Parameters
        ----------
        group : sequence of str
            Parallel units switched on and off (seed Sec. 2.7).
        include_empty : bool
            Also yield the configuration with every unit of ``group`` off.
        **options
            ``unconnected`` and ``sparse`` of :meth:`global_model`.

        Yields
        ------
        units_on : tuple of str
            Units of ``group`` switched on, in ``group`` order.
        model : StateSpace
            The plant-wide model of that configuration.

        Raises
        ------
        StructureError
            A name in ``group`` is not a unit, or a configuration cannot be
            assembled.
        """
        for n in group:
            self[n]
        for size in range(len(group), -1 if include_empty else 0, -1):
            for on in itertools.combinations(group, size):
                variant = self.copy()
                variant.switch_on(*on)
                off = [n for n in group if n not in on]
                if off:
                    variant.switch_off(*off)
                yield on, variant.global_model(**options)

    # -------------------------------------------------------------- storage
    def to_dict(self) -> dict[str, Any]:
        """JSON-safe description: topology, on/off states and submodel models.

        Returns
        -------
        dict
            ``kind = "plant"``, ``name``, ``Ts``, ``inputs``, ``outputs`` and
            ``connections`` as ``{source: gain}`` tables, and ``submodels`` with
            each unit's model document (and polynomial model, if any);
            :meth:`from_dict` reads it back.
        """
        return {
            "kind": "plant",
            "name": self.name,
            "Ts": self._Ts,
            "inputs": list(self._inputs),
            "outputs": {k: _terms_dict(v) for k, v in self._outputs.items()},
            "submodels": {
                n: {
                    "active": u.active,
                    "model": None if u.model is None else u.model.to_dict(),
                    **({} if u.polynomial is None else {"polynomial": u.polynomial.to_dict()}),
                    "inputs": list(u.inputs),
                    "outputs": list(u.outputs),
                }
                for n, u in self._units.items()
            },
            "connections": {k: _terms_dict(v) for k, v in self._connections.items()},
        }

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> Plant:
        """Rebuild a plant written by :meth:`to_dict` (every change validated as it is made).

        Parameters
        ----------
        values : mapping
            The document of :meth:`to_dict` (e.g. parsed from JSON).

        Returns
        -------
        Plant
            The same topology, on/off states and models.

        Raises
        ------
        StructureError
            A field is missing or malformed, or the topology is inconsistent.
        """
        try:
            plant = cls(values.get("name"), values["Ts"])
            if values["inputs"]:
                plant.add_input(*values["inputs"])
            for name, spec in values["submodels"].items():
                active = bool(spec.get("active", True))
                if spec.get("polynomial") is not None:
                    plant.add_submodel(name, PolynomialModel.from_dict(spec["polynomial"]), active)
                elif spec.get("model") is None:
                    plant.declare_submodel(name, spec["inputs"], spec["outputs"], active)
                else:
                    plant.add_submodel(name, StateSpace.from_dict(spec["model"]), active)
            for target, terms in values.get("connections", {}).items():
                plant.connect(target, terms)
            for name, terms in values.get("outputs", {}).items():
                plant.add_output(name, terms)
        except (KeyError, TypeError, AttributeError) as exc:
            raise StructureError(f"malformed plant description: missing or wrong field {exc}.") from None
        return plant

    def describe(self) -> str:
        """Human-readable listing of submodels, signals and connections.

        Returns
        -------
        str
            One line per unit (on/off, signals, states, stability), then the
            connections, the external outputs and any unconnected inputs.
        """
        lines = [repr(self), "submodels:"]
        for u in self._units.values():
            state = "on " if u.active else "off"
            if u.model is None:
                info = "not identified"
            else:
                stable = "stable" if u.model.n_states == 0 or u.model.is_stable() else "NOT stable"
                info = f"{u.model.n_states} states, {stable}"
            lines.append(f"  [{state}] {u.name}: inputs {list(u.inputs)} outputs {list(u.outputs)}; {info}")
        lines.append("connections:")
        lines += [f"  {t} = {format_terms(v)}" for t, v in self._connections.items()]
        lines.append("external outputs:")
        lines += [f"  {t} = {format_terms(v) if v else '0'}" for t, v in self._outputs.items()]
        loose = self.unconnected_inputs()
        if loose:
            lines.append(f"unconnected inputs: {list(loose)}")
        return "\n".join(lines)


def _terms_dict(terms: tuple[Term, ...]) -> dict[str, float]:
    return {t.source: t.gain for t in terms}


def _short(names: Sequence[str], limit: int = 12) -> str:
    shown = ", ".join(repr(n) for n in names[:limit])
    return f"[{shown}{', ...' if len(names) > limit else ''}] ({len(names)})" if len(names) > limit else f"[{shown}]"
