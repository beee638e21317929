"""Edits of an exported artefact's ``policy.json`` shared by the weights-only tests of every domain."""

from __future__ import annotations


def arch_edit(module: str, field: str, value):
    """An edit ``(meta, out)`` that sets ``modules.<module>.weights.architecture.<field>`` to ``value``
    (deletes it when ``value`` is ``KeyError``)."""

    def edit(meta, out):
        arch = meta["modules"][module]["weights"]["architecture"]
        if value is KeyError:
            del arch[field]
        else:
            arch[field] = value

    return edit
