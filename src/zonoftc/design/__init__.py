"""Gain design: LMI synthesis with certificates (lmi) and cached gain schedules (gains)."""

from zonoftc.design.gains import (
    C_PAIR,
    DesignOptions,
    Designs,
    default_cache_dir,
    design_key,
    load_or_design,
)
from zonoftc.design.lmi import (
    Certificate,
    FeedbackDesign,
    FeedbackLMIOptions,
    ObserverDesign,
    ObserverLMIOptions,
    design_feedback,
    design_observer,
    verify_feedback,
    verify_observer,
)

__all__ = [
    "C_PAIR",
    "Certificate",
    "DesignOptions",
    "Designs",
    "FeedbackDesign",
    "FeedbackLMIOptions",
    "ObserverDesign",
    "ObserverLMIOptions",
    "default_cache_dir",
    "design_feedback",
    "design_key",
    "design_observer",
    "load_or_design",
    "verify_feedback",
    "verify_observer",
]
