"""Exporters from the shared schema to the formats other tools read (COCO/RefCOCO, ...)."""
