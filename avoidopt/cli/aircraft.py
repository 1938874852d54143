"""``avoidopt aircraft``: an aircraft model resolved, OpenAP's with its provenance."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from avoidopt.cli._app import EXIT_OK, AsJson, Debug, app, out, run


@app.command()
def aircraft(
    ref: Annotated[str, typer.Argument(help="openap:<type>[/<engine>], a built-in id "
                                            "(b767-300) or an aircraft YAML file.")],
    configuration: Annotated[str, typer.Option(help="OpenAP types: clean, approach or "
                                                    "landing.")] = "clean",
    mass_fraction: Annotated[float | None, typer.Option(
        help="OpenAP types: mass as OEW + this fraction of (MTOW - OEW).")] = None,
    as_json: AsJson = False,
    debug: Debug = False,
) -> None:
    """Print an aircraft model as YAML (for OpenAP types, each number's provenance too)."""

    def body() -> int:
        from avoidopt.aircraft.data import load_aircraft
        from avoidopt.aircraft.from_openap import MASS_FRACTION, openap_model, parse_ref, to_yaml

        request = parse_ref(ref)
        if request is None:  # a built-in or a file: as it is
            data = load_aircraft(ref).model_dump(mode="json")
            text, prov = None, {}
        else:
            code = str(request.pop("openap"))
            frac = MASS_FRACTION if mass_fraction is None else mass_fraction
            data, prov = openap_model(code, request.get("engine"), configuration, frac)
            load_aircraft(data)  # the model validates as a file would
            text = to_yaml(data, prov)
        if as_json:
            print(json.dumps({"aircraft": data, "provenance": prov}, indent=1))
        else:
            import yaml

            out.print(text or yaml.safe_dump(data, sort_keys=False), markup=False,
                      highlight=False, end="")
        return EXIT_OK

    run(debug, body, as_json)
