"""The ``isgmt-data`` command group (commands live in sibling modules, one per command)."""

from isgmt_data.cli.common import new_app

app = new_app(
    "From levelX drone recordings to a naturalistic density of driver aggressiveness β.\n\n"
    "Typical chain: isgmt-data extract --dataset inD --location heckstrasse "
    "→ betas.parquet, then isgmt-data fit-kde → kde.pkl."
)
