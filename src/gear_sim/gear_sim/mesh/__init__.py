"""The quasi-static mesh model: generated tooth geometry, compliance, contacts, load sharing.

``geometry`` (rack-generated profiles) -> ``compliance`` (potential energy + Sainsot fillet +
Weber-Banaschek contact) -> ``contacts`` -> ``load_sharing`` (eq. 2) -> ``quasistatic`` (LTE,
load sharing, pressure angle, the dynamic model's ``tables``); ``plots`` draws the results.
"""
