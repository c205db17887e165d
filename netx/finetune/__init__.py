"""Fine-tuning of the SDNN itself on the chip's arithmetic, by DAgger from the ANN: the conversion's finetune
stage for any actor (``distil``) and Astrobee's ``neuroflyer finetune`` (``train``, ``rollouts``, ``pipeline``),
on one differentiable chip model (``chip_model``), one file reader and writer (``netx_file``) and one inner
training loop (``train.train_epochs``)."""
