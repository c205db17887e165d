import torch

from neuroflyer.models.actor import fold_normalizer, make_actor


def test_folding_the_normaliser_keeps_the_function():
    torch.manual_seed(0)
    actor = make_actor()
    mean, std = torch.randn(12), torch.rand(12) + 0.5
    x = torch.randn(32, 12)
    expected = actor((x - mean) / std)
    fold_normalizer(actor, mean, std)
    torch.testing.assert_close(actor(x), expected, atol=1e-5, rtol=1e-5)
