"""Fine-tuning of the SDNN itself on the chip's arithmetic (``neuroflyer finetune``), by DAgger from the ANN."""
