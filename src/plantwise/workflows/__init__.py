"""End-to-end jobs and the bundled demo plant."""

from plantwise.workflows.boiler_house import BOILERS, boiler_house, header_unit
from plantwise.workflows.demo import UnitDemoResult, boiler_arx, boiler_unit, run_unit_demo

__all__ = ["boiler_unit", "boiler_arx", "run_unit_demo", "UnitDemoResult", "boiler_house", "header_unit", "BOILERS"]
from plantwise.workflows.bundled import BOILER_HOUSE_FILE, bundled_boiler_house, write_boiler_house_description

__all__ += ["BOILER_HOUSE_FILE", "bundled_boiler_house", "write_boiler_house_description"]
from plantwise.workflows.run import RunResult, run_workflow  # noqa: E402
from plantwise.workflows.settings import WorkflowSettings, read_settings  # noqa: E402
from plantwise.workflows.steam_network import network_spec, simulate_network, steam_network, write_demo  # noqa: E402

__all__ += ["run_workflow", "RunResult", "read_settings", "WorkflowSettings", "steam_network", "network_spec",
            "simulate_network", "write_demo"]
