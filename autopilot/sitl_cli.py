"""``formation sitl``: the SITL's command (``sitl.cli``) with its MISSION form read here.

``sitl`` does not read mission files; this module loads the mission and hands ``sitl.cli`` its
vehicles and configuration.  ``--vehicle quad:NAME`` is handled by ``sitl.cli`` itself.
"""

from __future__ import annotations

import argparse

from sitl import cli as sitl_cli
from sitl.config import VehicleSpec
from sitl.server import SitlConfig, SitlServer

from .mission import MissionError, load_mission
from .sitl_specs import sitl_config, vehicle_specs

add_arguments = sitl_cli.add_arguments


def mission_vehicles(path: str) -> tuple[list[VehicleSpec], SitlConfig]:
    """The vehicles and configuration of the mission file at ``path``; a bad file is a ``UsageError``."""
    try:
        mission = load_mission(path)
    except MissionError as exc:
        raise sitl_cli.UsageError(str(exc)) from None
    return vehicle_specs(mission), sitl_config(mission)


def build_server(args: argparse.Namespace) -> SitlServer:
    return sitl_cli.build_server(args, mission_vehicles)


def run(args: argparse.Namespace) -> int:
    return sitl_cli.run(args, mission_vehicles)
