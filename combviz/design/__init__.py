"""Design files: the pydantic models of designs and sessions (model), reading them with
overrides and every problem as one message naming file, key and value (load), the shipped
assets (assets), and the check and designs commands. Split across two layers: model and
assets at the bottom, load (which expands a combustor template) above combustor and wear."""
