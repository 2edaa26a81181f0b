# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared by the bpy-module tests."""
import pytest


@pytest.fixture(scope="module")
def registered():
    """The extension registered in the bpy module for one test module."""
    pytest.importorskip("bpy")
    from contact_edit_ext import register, unregister
    register()
    yield
    unregister()

