"""Plant description files: a hand-written topology (TOML or YAML) and an ``.npz`` of matrices.

A plant is described by two files with the same stem. The topology file
(``plant.toml``, ``plant.yaml`` or ``plant.yml``) is meant to be written and
read by people: external inputs and outputs, the submodels with their signal
names and on/off state, and the connections as expressions
(:mod:`plantwise.plant.expressions`)::

    inputs = ["FF", "SD"]

    [plant]
    name = "boiler house"
    Ts = "continuous"            # or the sample time in seconds, e.g. 1.0

    [submodels.boiler1]
    inputs = ["FF", "p"]
    outputs = ["SF"]
    states = ["steam_generation", "drum_pressure"]
    matrices = true              # A, B, C, D are in plant.npz
    active = true                # false: switched off

    [submodels.header]           # declared, to be identified: no matrices yet
    inputs = ["SF", "SD"]
    outputs = ["p"]

    [connections]
    "boiler1.FF" = "FF"
    "boiler1.p" = "header.p"
    "header.SF" = "sum(boiler*.SF)"
    "header.SD" = "SD + 100*header.p"

    [outputs]
    p = "header.p"

The matrices file (``plant.npz``, written with :func:`numpy.savez`, read with
``allow_pickle=False``) holds, for each submodel with ``matrices = true``, the
arrays ``<unit>/A``, ``<unit>/B``, ``<unit>/C``, ``<unit>/D`` (float64); a
sparse matrix is stored as its CSR triplet ``<unit>/A.data``,
``<unit>/A.indices``, ``<unit>/A.indptr`` and ``<unit>/A.shape``. A submodel
table may also give ``model_name`` (the name of its StateSpace) and ``Ts``
(where the model's sample time differs from the plant's within rounding).

:func:`write_plant` followed by :func:`read_plant` gives back the same plant:
``read_plant(path).to_dict() == plant.to_dict()``, with matrices bit for bit.
No pickle is involved anywhere.
"""

from __future__ import annotations

import os
import re
import tomllib
import zipfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from plantwise._files import atomic_write
from plantwise.errors import FileFormatError, PlantwiseError, StructureError
from plantwise.models import StateSpace
from plantwise.plant.expressions import Term, format_terms, parse_terms
from plantwise.plant.plant import Plant, Submodel

__all__ = ["read_plant", "read_document", "write_plant", "matrices_path", "FORMAT_VERSION", "WORKFLOW_KEYS"]

FORMAT_VERSION = 1
_FORMATS = {".toml": "toml", ".yaml": "yaml", ".yml": "yaml"}
_CONTINUOUS = "continuous"
_MATRICES = ("A", "B", "C", "D")
_CSR_PARTS = ("data", "indices", "indptr", "shape")
_TOP_KEYS = {"plant", "inputs", "submodels", "connections", "outputs"}
# Settings of the plant-wide workflow (plantwise.workflows.settings); read_plant passes over them.
WORKFLOW_KEYS = {"identification", "reduction", "detection", "uncertainty", "data"}
_PLANT_KEYS = {"name", "Ts", "version", "inputs"}
_SUBMODEL_KEYS = {"inputs", "outputs", "states", "active", "matrices", "model_name", "Ts"}
_ZERO_OUTPUT = "0"


def matrices_path(path: str | os.PathLike[str]) -> Path:
    """The ``.npz`` matrices file that belongs to a topology file (same folder and stem).

    Parameters
    ----------
    path : str or path-like
        Topology file (``.toml``, ``.yaml`` or ``.yml``).

    Returns
    -------
    Path
        ``path`` with the suffix ``.npz``; the file need not exist.

    Notes
    -----
    The description keeps the topology (seed Sec. 2.1: submodels and the
    interconnection by names) apart from the submodel matrices.

    Examples
    --------
    >>> matrices_path("plants/boiler_house.toml").as_posix()
    'plants/boiler_house.npz'
    """
    return Path(path).with_suffix(".npz")


def _format_of(path: Path) -> str:
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        hint = (
            " The .npz holds only the matrices; pass the topology file next to it."
            if path.suffix.lower() == ".npz" else ""
        )
        raise FileFormatError(
            f"{path}: a plant description is a .toml, .yaml or .yml topology file; got "
            f"suffix {path.suffix!r}.{hint}"
        )
    return fmt


@contextmanager
def _located(path: Path, where: str) -> Iterator[None]:
    """Prefix plantwise errors raised while building the plant with the file and key."""
    try:
        yield
    except PlantwiseError as exc:
        raise type(exc)(f"{path}: {where}: {exc}") from None


# ---------------------------------------------------------------------- reading
def read_plant(path: str | os.PathLike[str]) -> Plant:
    """Read a plant from a topology file and the ``.npz`` of matrices next to it.

    Parameters
    ----------
    path : str or path-like
        ``.toml``, ``.yaml`` or ``.yml`` topology file. The matrices are read from
        :func:`matrices_path` ``(path)``, which is needed only when a submodel
        says ``matrices = true``.

    Returns
    -------
    Plant
        Submodels with ``matrices = true`` carry their StateSpace models; the
        others are declared (:meth:`Plant.declare_submodel`) and wait to be
        identified.

    Raises
    ------
    FileFormatError
        A file is missing or unreadable, the topology is not valid TOML/YAML,
        a key is missing, unknown or of the wrong type, or the ``.npz`` lacks a
        submodel's matrices or holds one whose shape does not match the
        submodel's declared signals. The message names the file and the key.
    StructureError
        The topology is readable but inconsistent: a connection names an
        unknown submodel or signal, an expression cannot be parsed, names clash.

    Examples
    --------
    >>> from plantwise.workflows import BOILER_HOUSE_FILE
    >>> plant = read_plant(BOILER_HOUSE_FILE)
    >>> plant.global_model().n_states
    7
    """
    path = Path(path)
    return _build(_Topology(read_document(path), path), path)


def read_document(path: str | os.PathLike[str]) -> Any:
    """The parsed topology file (TOML or YAML) as plain Python values, unchecked.

    Raises
    ------
    FileFormatError
        The file is missing, unreadable, or not valid TOML/YAML.
    """
    path = Path(path)
    fmt = _format_of(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"cannot read the plant description {path}: {_reason(exc)}.") from None
    return _parse_toml(text, path) if fmt == "toml" else _parse_yaml(text, path)


def _reason(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or str(exc)


def _parse_toml(text: str, path: Path) -> Any:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(
            f"{path} is not valid TOML: {exc}. Fix the syntax there; quote keys that contain "
            'a dot, e.g. "boiler1.FF" = "FF".'
        ) from None


def _yaml_loader() -> type:
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class UniqueKeyLoader(base):  # type: ignore[misc, valid-type]
        """Safe loader that refuses repeated keys (PyYAML keeps the last one silently)."""

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    repeated = key in seen
                    seen.add(key)
                except TypeError:
                    continue
                if repeated:
                    raise yaml.constructor.ConstructorError(
                        "while reading a mapping", node.start_mark, f"found the key {key!r} twice",
                        key_node.start_mark,
                    )
            return super().construct_mapping(node, deep=deep)

    return UniqueKeyLoader


def _parse_yaml(text: str, path: Path) -> Any:
    import yaml

    try:
        return yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise FileFormatError(
            f"{path} is not valid YAML: {exc}. Fix the syntax there; quote expressions that "
            "start with '*', '-' or '[' and names such as yes/no/on/off."
        ) from None


class _Topology:
    """Typed access to the parsed topology, with errors that name the file and the key."""

    def __init__(self, doc: Any, path: Path) -> None:
        self.path = path
        if not isinstance(doc, Mapping):
            raise FileFormatError(
                f"{path}: the topology must be a table of keys ([plant], inputs, [submodels], "
                f"[connections], [outputs]); got {type(doc).__name__}."
            )
        self._unknown(doc, _TOP_KEYS | WORKFLOW_KEYS, "the top level")
        plant = self.table(doc, "plant", "plant", required=True)
        self._unknown(plant, _PLANT_KEYS, "[plant]")
        version = plant.get("version", FORMAT_VERSION)
        if version != FORMAT_VERSION or isinstance(version, bool):
            raise FileFormatError(
                f"{path}: plant.version = {version!r}, but this plantwise reads version {FORMAT_VERSION}; "
                "upgrade plantwise or rewrite the file with write_plant."
            )
        self.name = plant.get("name")
        if self.name is not None and not isinstance(self.name, str):
            raise FileFormatError(f"{path}: plant.name must be a string; got {self.name!r}. Quote it.")
        if "Ts" not in plant:
            raise FileFormatError(
                f'{path}: [plant] lacks Ts; write Ts = "{_CONTINUOUS}" or the sample time in seconds, '
                "e.g. Ts = 1.0."
            )
        self.Ts = self.sample_time(plant["Ts"], "plant.Ts")
        if "inputs" in doc and "inputs" in plant:
            raise FileFormatError(
                f"{path}: inputs are given both at the top level and in [plant]; keep one list."
            )
        self.inputs = self.names(doc["inputs"] if "inputs" in doc else plant.get("inputs", []),
                                 "inputs" if "inputs" in doc else "plant.inputs")
        self.submodels = {
            str(name): self.submodel(spec, str(name))
            for name, spec in self.table(doc, "submodels", "submodels").items()
        }
        self.connections = self.expressions(self.table(doc, "connections", "connections"), "connections")
        self.outputs = self.expressions(self.table(doc, "outputs", "outputs"), "outputs")

    def fail(self, message: str) -> FileFormatError:
        return FileFormatError(f"{self.path}: {message}")

    def _unknown(self, table: Mapping[str, Any], allowed: set[str], where: str) -> None:
        extra = sorted(str(k) for k in table if k not in allowed)
        if extra:
            raise self.fail(f"unknown keys {extra} in {where}; the keys there are {sorted(allowed)}.")

    def table(self, parent: Mapping[str, Any], key: str, where: str, required: bool = False) -> Mapping[str, Any]:
        if key not in parent:
            if required:
                raise self.fail(f'the [{where}] table is missing; start the file with [{where}] and Ts = ...')
            return {}
        value = parent[key]
        if not isinstance(value, Mapping):
            raise self.fail(f"{where} must be a table of keys; got {type(value).__name__} {value!r}.")
        return value

    def sample_time(self, value: Any, where: str) -> float | None:
        if value == _CONTINUOUS:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
            hint = " (it is a string: YAML reads 1e-3 as text; write 1.0e-3)" if _numeric_text(value) else ""
            raise self.fail(
                f'{where} = {value!r}: write "{_CONTINUOUS}" or a positive sample time in seconds, '
                f"e.g. 1.0{hint}."
            )
        return float(value)

    def names(self, value: Any, where: str) -> tuple[str, ...]:
        if not isinstance(value, list):
            raise self.fail(f'{where} must be a list of signal names, e.g. ["FF", "p"]; got {value!r}.')
        bad = [v for v in value if not isinstance(v, str)]
        if bad:
            raise self.fail(
                f"{where} lists {bad}, which are not strings; quote every name (YAML reads yes/no/on/off "
                "and numbers as other types)."
            )
        return tuple(value)

    def flag(self, spec: Mapping[str, Any], key: str, where: str, default: bool) -> bool:
        value = spec.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(f"{where}.{key} must be true or false; got {value!r}.")
        return value

    def submodel(self, spec: Any, name: str) -> dict[str, Any]:
        where = f"submodels.{name}"
        if not isinstance(spec, Mapping):
            raise self.fail(
                f"{where} must be a table with inputs, outputs (and states, matrices, active); got {spec!r}."
            )
        self._unknown(spec, _SUBMODEL_KEYS, f"[{where}]")
        for key in ("inputs", "outputs"):
            if key not in spec:
                raise self.fail(f'[{where}] lacks {key}; list the names of its {key}, e.g. {key} = ["u1"].')
        matrices = self.flag(spec, "matrices", where, False)
        out: dict[str, Any] = {
            "inputs": self.names(spec["inputs"], f"{where}.inputs"),
            "outputs": self.names(spec["outputs"], f"{where}.outputs"),
            "active": self.flag(spec, "active", where, True),
            "matrices": matrices,
            "model_name": spec.get("model_name"),
        }
        if out["model_name"] is not None and not isinstance(out["model_name"], str):
            raise self.fail(f"{where}.model_name must be a string; got {out['model_name']!r}.")
        if matrices:
            if "states" not in spec:
                raise self.fail(
                    f"[{where}] has matrices = true but no states; list its state names "
                    '(e.g. states = ["x0", "x1"]; [] for a static gain).'
                )
            out["states"] = self.names(spec["states"], f"{where}.states")
            out["Ts"] = self.sample_time(spec["Ts"], f"{where}.Ts") if "Ts" in spec else self.Ts
        else:
            given = sorted(k for k in ("states", "Ts", "model_name") if k in spec)
            if given:
                raise self.fail(
                    f"[{where}] gives {given} but matrices = false (declared, not identified); "
                    "those come with the model: remove them, or set matrices = true and store its "
                    f"matrices in {matrices_path(self.path).name}."
                )
        return out

    def expressions(self, table: Mapping[str, Any], section: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in table.items():
            where = f'[{section}] "{key}"'
            if isinstance(value, str):
                out[str(key)] = value
            elif isinstance(value, Mapping) and value and all(
                isinstance(g, (int, float)) and not isinstance(g, bool) for g in value.values()
            ):
                out[str(key)] = {str(k): float(g) for k, g in value.items()}
            elif isinstance(value, Mapping):
                raise self.fail(
                    f"{where}: expected an expression such as \"sum(boiler*.SF)\" or a table "
                    f"{{source = gain}}; got {value!r}. In TOML quote a target that contains a dot, "
                    'e.g. "boiler1.FF" = "FF" (an unquoted dot makes a nested table).'
                )
            else:
                raise self.fail(
                    f'{where}: expected an expression string such as "SD + 100*header.p"; got {value!r}. '
                    "Quote it."
                )
        return out


def _numeric_text(value: Any) -> bool:
    try:
        return isinstance(value, str) and float(value) > 0
    except ValueError:
        return False


def _build(top: _Topology, path: Path) -> Plant:
    with _located(path, "[plant]"):
        plant = Plant(top.name, top.Ts)
    if top.inputs:
        with _located(path, "inputs"):
            plant.add_input(*top.inputs)
    npz = matrices_path(path)
    identified = [n for n, s in top.submodels.items() if s["matrices"]]
    with _Matrices(npz, path, required=bool(identified)) as arrays:
        for name, spec in top.submodels.items():
            with _located(path, f"[submodels.{name}]"):
                if spec["matrices"]:
                    plant.add_submodel(name, arrays.model(name, spec), spec["active"])
                else:
                    plant.declare_submodel(name, spec["inputs"], spec["outputs"], spec["active"])
        arrays.check_all_used(identified)
    for target, expression in top.connections.items():
        where = f'[connections] "{target}"'
        unit = target.split(".", 1)[0]
        if "." not in target or unit not in top.submodels:
            raise StructureError(
                f"{path}: {where}: the target must be a submodel input written unit.signal, and "
                f"{unit!r} is not a submodel; declare it under [submodels.{unit}] or fix the name "
                f"(submodels: {sorted(top.submodels)})."
            )
        with _located(path, where):
            plant.connect(target, expression)
    zero = []
    for name, expression in top.outputs.items():
        if isinstance(expression, str) and expression.strip() == _ZERO_OUTPUT:
            zero.append(name)
            continue
        with _located(path, f'[outputs] "{name}"'):
            plant.add_output(name, expression)
    if zero:
        plant = _with_zero_outputs(plant, list(top.outputs), zero, path)
    return plant


def _with_zero_outputs(plant: Plant, order: list[str], zero: list[str], path: Path) -> Plant:
    """Rebuild with outputs that read nothing (left when all their sources were removed).

    ``Plant.add_output`` needs at least one source; :meth:`Plant.from_dict` is the
    public way to restore such an output, in the file's order.
    """
    values = plant.to_dict()
    defined = values["outputs"]
    values["outputs"] = {name: ({} if name in zero else defined[name]) for name in order}
    with _located(path, "[outputs]"):
        return Plant.from_dict(values)


class _Matrices:
    """The ``.npz`` of submodel matrices, opened lazily and checked against the topology."""

    def __init__(self, npz: Path, topology: Path, required: bool) -> None:
        self.npz, self.topology, self.required = npz, topology, required
        self._file: Any = None
        self.keys: set[str] = set()

    def __enter__(self) -> _Matrices:
        if not self.npz.exists():
            if self.required:
                raise FileFormatError(
                    f"{self.npz} is missing: {self.topology.name} lists submodels with matrices = true, "
                    f"whose matrices belong in that file. Write both files with write_plant, or set "
                    "matrices = false for submodels that are not identified yet."
                )
            return self
        try:
            self._file = np.load(self.npz, allow_pickle=False)
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise FileFormatError(
                f"{self.npz} is not a readable .npz archive ({exc}); rewrite it with write_plant "
                "or numpy.savez."
            ) from None
        if not isinstance(self._file, np.lib.npyio.NpzFile):
            raise FileFormatError(f"{self.npz} holds a single array, not an .npz archive of named matrices.")
        self.keys = set(self._file.files)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self._file.close()

    def fail(self, message: str) -> FileFormatError:
        return FileFormatError(f"{self.npz}: {message}")

    def array(self, key: str) -> np.ndarray:
        try:
            return self._file[key]
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            raise self.fail(
                f"cannot read the array {key!r} ({exc}); store plain numeric arrays (no objects, no pickle)."
            ) from None

    def numeric(self, key: str, kinds: str, what: str) -> np.ndarray:
        arr = self.array(key)
        if arr.dtype.kind not in kinds:
            raise self.fail(f"{key!r} has dtype {arr.dtype}; {what}.")
        return arr

    def matrix(self, unit: str, letter: str, shape: tuple[int, int], meaning: str) -> np.ndarray | sp.csr_array:
        key = f"{unit}/{letter}"
        dense = key in self.keys
        sparse_parts = [f"{key}.{part}" for part in _CSR_PARTS]
        present = [k for k in sparse_parts if k in self.keys]
        if dense and present:
            raise self.fail(f"{key!r} is stored both dense and as CSR parts {present}; keep one.")
        if not dense and not present:
            raise self.fail(
                f"lacks the matrix {key!r} of submodel {unit!r} (or its CSR parts {key}.data/.indices/"
                f".indptr/.shape); {self.topology.name} says matrices = true. Add it, or set matrices = "
                "false to declare the submodel without a model."
            )
        if dense:
            arr = self.numeric(key, "fiu", "matrices must be real numbers")
            if arr.shape != shape:
                raise self.fail(
                    f"{key!r} has shape {arr.shape}, but the signals declared for {unit!r} in "
                    f"{self.topology.name} make it {meaning} = {shape}; fix the matrix or the lists "
                    "of inputs, outputs and states."
                )
            return arr.astype(float, copy=False)
        missing = [k for k in sparse_parts if k not in self.keys]
        if missing:
            raise self.fail(f"the sparse matrix {key!r} lacks {missing}; a CSR matrix needs data, indices, indptr, shape.")
        return self.csr(key, shape, meaning, unit)

    def csr(self, key: str, shape: tuple[int, int], meaning: str, unit: str) -> sp.csr_array:
        data = self.numeric(f"{key}.data", "fiu", "matrices must be real numbers")
        indices = self.numeric(f"{key}.indices", "iu", "indices must be integers")
        indptr = self.numeric(f"{key}.indptr", "iu", "indptr must be integers")
        stored = self.numeric(f"{key}.shape", "iu", "shape must be two integers")
        if stored.shape != (2,) or tuple(int(s) for s in stored) != shape:
            raise self.fail(
                f"{key!r} has shape {stored.tolist()}, but the signals declared for {unit!r} in "
                f"{self.topology.name} make it {meaning} = {shape}; fix the matrix or the signal lists."
            )
        rows, cols = shape
        consistent = (
            data.ndim == indices.ndim == indptr.ndim == 1
            and indptr.size == rows + 1
            and indices.size == data.size
            and (indptr.size == 0 or (indptr[0] == 0 and indptr[-1] == data.size))
            and bool(np.all(np.diff(indptr) >= 0))
            and (indices.size == 0 or (indices.min() >= 0 and indices.max() < cols))
        )
        if not consistent:
            raise self.fail(
                f"the CSR parts of {key!r} are inconsistent (indptr needs {rows + 1} non-decreasing entries "
                f"from 0 to len(data), indices one per datum in [0, {cols})); rewrite them from a "
                "scipy.sparse.csr_array."
            )
        return sp.csr_array((data.astype(float, copy=False), indices, indptr), shape=shape)

    def model(self, unit: str, spec: Mapping[str, Any]) -> StateSpace:
        n, m, p = len(spec["states"]), len(spec["inputs"]), len(spec["outputs"])
        A = self.matrix(unit, "A", (n, n), "(states, states)")
        B = self.matrix(unit, "B", (n, m), "(states, inputs)")
        C = self.matrix(unit, "C", (p, n), "(outputs, states)")
        D = self.matrix(unit, "D", (p, m), "(outputs, inputs)")
        if sp.issparse(D):
            D = D.toarray()
        try:
            return StateSpace(
                A, B, C, D, Ts=spec["Ts"], input_names=spec["inputs"], output_names=spec["outputs"],
                state_names=spec["states"], name=spec["model_name"],
            )
        except PlantwiseError as exc:
            raise self.fail(f"the matrices of submodel {unit!r} do not form a model: {exc}") from None

    def check_all_used(self, identified: list[str]) -> None:
        expected = {f"{u}/{x}" for u in identified for x in _MATRICES}
        stray = sorted(k for k in self.keys if k.split(".", 1)[0] not in expected)
        if stray:
            units = sorted({k.split("/", 1)[0] for k in stray})
            raise self.fail(
                f"holds arrays {stray[:8]}{' ...' if len(stray) > 8 else ''} for {units}, which "
                f"{self.topology.name} does not list with matrices = true; set matrices = true there, "
                "or rewrite the archive with write_plant."
            )


# ---------------------------------------------------------------------- writing
def write_plant(plant: Plant, path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write a plant as a topology file and an ``.npz`` of matrices with the same stem.

    Parameters
    ----------
    plant : Plant
        Identified submodels are written with their matrices, declared ones
        with their signals only; on/off states, connections (as expressions)
        and external outputs are written as they are.
    path : str or path-like
        Topology file; its suffix chooses the format: ``.toml`` (tomli-w),
        ``.yaml`` or ``.yml`` (PyYAML). The matrices go to
        :func:`matrices_path` ``(path)``, replacing any file there.

    Returns
    -------
    (Path, Path)
        The topology file and the matrices file.

    Raises
    ------
    FileFormatError
        The suffix is not one of the above, or the files cannot be written.

    Notes
    -----
    Each file is written to a temporary file in the same folder and renamed
    into place, so a failed write never leaves a half-written description.
    Connections are written with :func:`plantwise.plant.format_terms`; a
    connection whose text would not read back as the same terms (e.g. a signal
    name with a space or '-') is written as a table ``{source = gain}``.
    """
    if not isinstance(plant, Plant):
        raise StructureError(f"write_plant expects a plantwise Plant; got {type(plant).__name__}.")
    path = Path(path)
    fmt = _format_of(path)
    doc, arrays = _document(plant)
    header = (
        f"plantwise plant description, format version {FORMAT_VERSION} (plantwise.plant.write_plant).\n"
        f"The matrices of the submodels with matrices = true are in {matrices_path(path).name}."
    )
    text = _dump_toml(doc, header) if fmt == "toml" else _dump_yaml(doc, header)
    npz = matrices_path(path)
    _atomic_write(npz, lambda f: np.savez(f, **arrays))
    _atomic_write(path, lambda f: f.write(text.encode("utf-8")))
    return path, npz


def _document(plant: Plant) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    head: dict[str, Any] = {"version": FORMAT_VERSION}
    if plant.name is not None:
        head["name"] = plant.name
    head["Ts"] = _CONTINUOUS if plant.Ts is None else plant.Ts
    submodels: dict[str, Any] = {}
    arrays: dict[str, np.ndarray] = {}
    for name, unit in plant.submodels.items():
        submodels[name] = _submodel_entry(unit, plant.Ts)
        if unit.model is not None:
            arrays.update(_model_arrays(name, unit.model))
    doc = {
        "inputs": list(plant.inputs),
        "plant": head,
        "submodels": submodels,
        "connections": {t: _expression(v) for t, v in plant.connections.items()},
        "outputs": {t: (_expression(v) if v else _ZERO_OUTPUT) for t, v in plant.outputs.items()},
    }
    return doc, arrays


def _submodel_entry(unit: Submodel, plant_Ts: float | None) -> dict[str, Any]:
    entry: dict[str, Any] = {"inputs": list(unit.inputs), "outputs": list(unit.outputs)}
    model = unit.model
    if model is not None:
        entry["states"] = list(model.state_names)
    entry["active"] = unit.active
    entry["matrices"] = model is not None
    if model is not None:
        if model.name is not None:
            entry["model_name"] = model.name
        if model.Ts != plant_Ts:
            entry["Ts"] = _CONTINUOUS if model.Ts is None else model.Ts
    return entry


def _model_arrays(unit: str, model: StateSpace) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    for letter in _MATRICES:
        M = getattr(model, letter)
        key = f"{unit}/{letter}"
        if sp.issparse(M):
            arrays[f"{key}.data"] = np.asarray(M.data, dtype=float)
            arrays[f"{key}.indices"] = np.asarray(M.indices)
            arrays[f"{key}.indptr"] = np.asarray(M.indptr)
            arrays[f"{key}.shape"] = np.asarray(M.shape, dtype=np.int64)
        else:
            arrays[key] = np.asarray(M, dtype=float)
    return arrays


def _expression(terms: tuple[Term, ...]) -> str | dict[str, float]:
    text = format_terms(terms)
    try:
        if parse_terms(text) == tuple(terms):
            return text
    except StructureError:
        pass
    return {t.source: t.gain for t in terms}


# tomli-w writes every array one item per line; items never contain a newline
# (multi-line strings are off), so short arrays can be joined onto one line.
_TOML_ARRAY = re.compile(r"\[\n((?: {4}[^\n]*,\n)+)\]")
_TOML_LINE = 100


def _join_short_array(match: re.Match[str]) -> str:
    items = [line.strip()[:-1] for line in match.group(1).splitlines()]
    joined = "[" + ", ".join(items) + "]"
    return joined if len(joined) <= _TOML_LINE else match.group(0)


def _dump_toml(doc: dict[str, Any], header: str) -> str:
    import tomli_w

    return _comment(header) + _TOML_ARRAY.sub(_join_short_array, tomli_w.dumps(doc))


def _dump_yaml(doc: dict[str, Any], header: str) -> str:
    import yaml

    base = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

    class FlowLists(base):  # type: ignore[misc, valid-type]
        """Signal lists on one line, tables as blocks."""

    FlowLists.add_representer(
        list, lambda dumper, data: dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True)
    )
    body = yaml.dump(doc, Dumper=FlowLists, sort_keys=False, default_flow_style=False, allow_unicode=True,
                     width=1000)
    return _comment(header) + body


def _comment(text: str) -> str:
    return "".join(f"# {line}\n" for line in text.splitlines())


def _atomic_write(target: Path, write: Callable[[Any], Any]) -> None:
    try:
        atomic_write(target, write)
    except OSError as exc:
        raise FileFormatError(f"cannot write {target}: {_reason(exc)}.") from None
