"""The contact dataset: schema, campaign storage, validated loading."""

from prcontact.lazy import lazy_namespace

# name -> the module that defines it (imported on first use: they need pandas)
_PUBLIC = {
    "Dataset": "prcontact.data.store",
    "CampaignStore": "prcontact.data.store",
    "load_dataset": "prcontact.data.store",
    "DatasetError": "prcontact.errors",
    "log_columns": "prcontact.data.schema",
    "schema_table": "prcontact.data.schema",
    "validate": "prcontact.data.schema",
    "ResultFolder": "prcontact.data.results",
    # the person's outcome of a contact, and how soon the robot detects it
    "ContactOutcome": "prcontact.data.outcome",
    "contact_outcome": "prcontact.data.outcome",
    "release_quantile": "prcontact.data.outcome",
    "release_shares": "prcontact.data.outcome",
    "detection_table": "prcontact.data.detection",
    "detection_summary": "prcontact.data.detection",
}
__all__ = [*_PUBLIC]
__getattr__, __dir__ = lazy_namespace(__name__, _PUBLIC)
