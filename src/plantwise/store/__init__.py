"""Model store: versioned submodels and plants with provenance (SQLite by default), diffs, CLI.

:class:`ModelStore` keeps every version of every named model as the JSON of
its ``to_dict()`` with searchable columns; :func:`diff_documents` compares two
versions; :mod:`plantwise.store.cli` is the ``plantwise store`` command group.
"""

from plantwise.store.diff import Change, ModelDiff, diff_documents
from plantwise.store.modelstore import ModelStore, VersionInfo
from plantwise.store.serialize import document_kind, from_document, to_document

__all__ = [
    "ModelStore",
    "VersionInfo",
    "ModelDiff",
    "Change",
    "diff_documents",
    "to_document",
    "from_document",
    "document_kind",
]
