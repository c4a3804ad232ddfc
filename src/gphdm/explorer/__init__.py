"""An interactive explorer of a trained model, its generated and embedded motions: one self-contained HTML
page (``gphdm explore``).

:func:`explorer_data` gathers what the page shows from a model (:mod:`gphdm.explorer.data`);
:func:`render_page` writes it into the page (:mod:`gphdm.explorer.page`, the script in
``explorer.js``); :func:`write_explorer` does both and saves the file atomically.
"""

from __future__ import annotations

from gphdm._files import atomic_write_text
from gphdm.explorer.data import explorer_data
from gphdm.explorer.page import render_page

__all__ = ["explorer_data", "render_page", "write_explorer"]


def write_explorer(model, path, **kwargs) -> dict:
    """Build the page for ``model`` (keyword arguments of :func:`explorer_data`) and write it to ``path``;
    returns the data."""
    data = explorer_data(model, **kwargs)
    atomic_write_text(path, render_page(data))
    return data
