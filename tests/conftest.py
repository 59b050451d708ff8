"""Shared fixtures: the ARMAR arm of Table I and its closed-form IK (a module may override them)."""

import pytest

import planner as pl


@pytest.fixture(scope="module")
def arm():
    return pl.robots.armar7()


@pytest.fixture(scope="module")
def ik(arm):
    return pl.ik.ArmarIK(arm)
