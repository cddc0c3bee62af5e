"""Readers and writers of the SPEC's file formats: captures, evaluation sets, model bundles.

Each format has one module here, used by every stage that touches it, so the schema and
its validation live in one place. Errors name the file and the field (`InputError`).
"""
