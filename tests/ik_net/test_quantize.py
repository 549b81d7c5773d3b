"""Q-format selection, per-channel int16 weights, the tanh and sine tables' measured errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ik_net.model import load_model
from ik_net.quantize import (
    QFormat,
    choose_qformat,
    input_scaling,
    quantize_model,
    sin_table,
    sin_worst_error,
    tanh_table,
    tanh_worst_error,
)


@pytest.fixture(scope="module")
def model():
    return load_model(None)


@pytest.fixture(scope="module")
def tables(model):
    return quantize_model(model)


@pytest.mark.parametrize("max_abs, frac", [(0.9, 15), (1.0, 14), (1.5, 14), (3.78, 13), (9.7, 11), (32767.0, 0), (40000.0, -1)])
def test_choose_qformat_keeps_most_bits_that_fit(max_abs, frac):
    q = choose_qformat(max_abs)
    assert q.frac == frac
    assert round(max_abs * 2.0**q.frac) <= 32767
    assert round(max_abs * 2.0 ** (q.frac + 1)) > 32767


def test_qformat_names_and_saturation():
    assert QFormat(15).name == "Q0.15" and QFormat(12).name == "Q3.12" and QFormat(12, bits=32).name == "Q19.12"
    assert list(QFormat(15).quantize(np.array([-2.0, -1.0, 0.5, 1.0, 2.0]))) == [-32768, -32768, 16384, 32767, 32767]


def test_weights_are_int16_per_row_with_bounded_error(model, tables):
    for layer, w, b in zip(tables.layers, model.weights, model.biases, strict=True):
        wi = np.array(layer.w).reshape(layer.n_out, layer.n_in)
        assert np.abs(wi).max() <= 32767 and np.abs(np.array(layer.b)).max() <= 32767
        for o in range(layer.n_out):
            frac = layer.w_q[o].frac
            # rounding error at most half an LSB of that row's format
            assert np.abs(w[o] - wi[o] / 2.0**frac).max() <= 0.5 * 2.0**-frac + 1e-15
            # the row uses its range: its largest weight needs the top bit (>= 16384 in magnitude)
            assert np.abs(wi[o]).max() >= 16384
            assert layer.b_lshift[o] >= 0 and layer.acc_rshift[o] >= 1
        assert abs(b - np.array(layer.b) / 2.0 ** np.array([q.frac for q in layer.b_q])).max() <= layer.b_max_err + 1e-15


def test_input_scaling_is_mapminmax(model):
    mids, mults, shifts = input_scaling(model)
    for i in range(3):
        lo_um, hi_um = model.in_min_m[i] * 1e6, model.in_max_m[i] * 1e6
        for p_um, u in ((lo_um, -1.0), (hi_um, 1.0), ((lo_um + hi_um) / 2, 0.0)):
            u_q14 = (round(p_um) - mids[i]) * mults[i] / 2.0 ** shifts[i]
            assert u_q14 / 2**14 == pytest.approx(u, abs=2e-4)
        assert mults[i] < 2**31


def test_tanh_table_error_measured_exhaustively():
    table, seg_shift = tanh_table()
    assert len(table) == 257 and seg_shift == 7 and table[0] == 0 and table[-1] == 32767
    err = tanh_worst_error(table, seg_shift)
    # interpolation of tanh with h = 1/32 bounds the chord error by h^2/8 max|tanh''| = 9.4e-5;
    # the half-lifted nodes split it (+rounding): measured 6.7e-5
    assert err < 8e-5
    plain = [min(round(math.tanh(i / 32) * 32768), 32767) for i in range(257)]
    assert err < tanh_worst_error(tuple(plain), seg_shift)


def test_sin_table_is_exact_at_the_edges_and_within_budget():
    t = sin_table()
    assert len(t) == 257 and t[0] == 0 and t[-1] == 2**30
    assert sin_worst_error(t) < 5e-6  # (pi/512)^2 / 8 = 4.7e-6


def test_tables_record_formats_and_hashes(model, tables):
    assert tables.model_hash == model.hash and tables.arm_hash == model.arm_hash
    assert tables.layer_sizes == (3, 10, 10, 10, 10, 4)
    assert tables.n_weights == model.n_params
    assert tables.out_lower_mdeg == (0, 0, 0, 0) and tables.out_range_mdeg == (90000, 60000, 60000, 90000)


def test_relu_models_are_refused(model):
    import copy

    relu = copy.deepcopy(model)
    relu.activation = "relu"
    with pytest.raises(ValueError, match="tanh"):
        quantize_model(relu)
