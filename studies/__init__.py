"""Study files: what to optimize, over which bounds, with which model, budget and stopping rule.

A study is a TOML file (the shipped ones are in this folder: `ankle2d`, `arm_ankle4d`, `forrester`),
addressed by name or by path. Defaults are the paper's values where they apply (DESIGN.md, "A study
file"); every key is checked, and a bad study gets an error that names the key.
"""
from simreal.studies.schema import Study, StudyError, load_study, parse_override, parse_study, shipped_studies

__all__ = ["Study", "StudyError", "load_study", "parse_override", "parse_study", "shipped_studies"]
