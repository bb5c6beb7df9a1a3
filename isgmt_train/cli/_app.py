"""The ``isgmt-train`` command group."""

from isgmt_data.cli.common import new_app

app = new_app(
    "Train ego policies against a β-conditioned social policy (GEP, GIS, NEP, CEIS) and "
    "evaluate them with cross-entropy importance sampling."
)
