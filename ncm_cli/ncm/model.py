"""The multiplex graph neural network (mGNN) and the Sinkhorn assignment layer.

Paper section 4.2 and appendix A, with the authors' code facts from the method notes:

- f_init: MLP (x, y, type) -> 32, shared by all four node sets: 6-32-64-128-256-32 with a
  one-hot type (``type_encoding: onehot``, default) or 3-32-... with the paper's scalar flag
  (``scalar``: type index / 3).
- N_l blocks, each = an intra-graph op then the inter-graph ops robot-frontier,
  robot-history-robot, frontier-history-goal in sequence.
  - Intra: 4-head attention within each set (q/k/v 32-32), update v + f_node([v, message]),
    f_node 64-64-32; one module per block, shared by the sets (the type is in the features).
  - Inter: edge logit f_edge([q_i, k_j, emb(d_ij)]) (f_edge 96-32-1, emb 1-32-32 on the normalised
    geodesic distance), softmax over the neighbours, the same residual f_node update.
    Robot <-> frontier updates both sets from the same input features; the history cross graphs
    send messages from history nodes to robots / frontiers only (history nodes are memory and
    are updated by their intra op), which halves the cost of the largest graph
    (frontiers x history goals). One distance embedding per cross graph, shared by its blocks,
    and run in a reduced form that is exact on the distance range (``DistanceEmbedding``).
- A node with no neighbour in a cross graph (no history yet, a robot that reaches nothing) keeps
  its features, so an empty history set equals no history op, and a padded batch equals its
  graphs run one by one.
- The affinity is the last block's robot->frontier edge logits. Everything after them in the
  last block cannot change the output, so it is not computed, and neither is that block's intra
  op on the history sets, whose output nothing reads (``affinity: correlation``, the ablation,
  needs the final features: robot . frontier / sqrt(32), and runs the full last block).
- Normalisation: the paper follows every FC layer with BatchNorm + ReLU; with tiny graphs of
  varying size batch statistics are meaningless, so the node MLPs (f_init, f_node) use LayerNorm +
  ReLU on their hidden layers (``norm: layer``, or ``none``) and end linear, so features and
  logits can be negative. The per-edge MLPs (emb, f_edge) have no norm: they run on every edge,
  where a LayerNorm would cost more than the rest of the network.
- Inference (autograd off) computes the weight-only parts of the edge MLPs once and keeps them
  until a weight changes (``MGNN.weight_terms``), and skips the autograd machinery (module hooks,
  ``EdgeLogits``' Function): the per-op overhead, not arithmetic, is most of a small graph's cost.
- Sinkhorn (SuperGlue style, log domain, ``sinkhorn_iters``): a learnable dustbin row and column
  absorb the mass of unmatched robots / frontiers, so the counts need not match; logits are
  multiplied by ``sinkhorn_scale`` (15, the authors') first, and the dustbin is dropped after.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from omegaconf import DictConfig
from torch import nn

from ncm_cli.errors import NcmError
from ncm_cli.ncm.graph import SETS, GraphBatch, history_cap

NEG = -1e9  # "never": a finite stand-in for -inf keeps gradients free of NaN
AFFINITIES = ("neural", "geodesic", "correlation")


@dataclass(frozen=True)
class Arch:
    """Everything that fixes a model's weights and their meaning (saved in checkpoints)."""

    affinity: str
    history: bool
    type_encoding: str
    hidden: int
    init_dims: tuple[int, ...]
    blocks: int
    heads: int
    edge_hidden: int
    dist_embed: int
    norm: str
    sinkhorn_scale: float
    dist_scale_m: float
    dist_clip: float
    # The graph's history cap (``planner.history_max_nodes``): it changes no weight, but a model
    # learns on the graphs it is given. Model files saved before the field existed were trained
    # unbounded: the default 0 reads them so. None (``from_cfg`` of a null key): not chosen yet,
    # the model file's value when one is loaded, else ``planner.new_model_history_max_nodes``.
    history_max_nodes: int | None = 0

    @staticmethod
    def from_cfg(cfg: DictConfig) -> "Arch":
        arch = Arch(
            affinity=str(cfg.affinity),
            history=bool(cfg.history),
            type_encoding=str(cfg.type_encoding),
            hidden=int(cfg.hidden),
            init_dims=tuple(int(d) for d in cfg.init_dims),
            blocks=int(cfg.blocks),
            heads=int(cfg.heads),
            edge_hidden=int(cfg.edge_hidden),
            dist_embed=int(cfg.dist_embed),
            norm=str(cfg.norm),
            sinkhorn_scale=float(cfg.sinkhorn_scale),
            dist_scale_m=float(cfg.dist_scale_m),
            dist_clip=float(cfg.dist_clip),
            history_max_nodes=history_cap(cfg),
        )
        arch.validate()
        return arch

    def validate(self) -> None:
        if self.affinity not in AFFINITIES:
            raise NcmError(f"planner.affinity={self.affinity!r} is not valid; choose one of: {', '.join(AFFINITIES)}")
        if self.type_encoding not in ("onehot", "scalar"):
            raise NcmError(f"planner.type_encoding={self.type_encoding!r} is not valid; choose onehot or scalar")
        if self.norm not in ("layer", "none"):
            raise NcmError(f"planner.norm={self.norm!r} is not valid; choose layer or none")
        if self.blocks < 1 or self.hidden < 1 or self.heads < 1 or self.hidden % self.heads:
            raise NcmError(
                f"planner.blocks >= 1 and planner.hidden divisible by planner.heads required "
                f"(blocks={self.blocks}, hidden={self.hidden}, heads={self.heads})"
            )

    def to_dict(self) -> dict:
        out = asdict(self)
        out["init_dims"] = list(self.init_dims)
        return out

    @staticmethod
    def from_dict(data: dict) -> "Arch":
        data = dict(data)
        data["init_dims"] = tuple(data["init_dims"])
        return Arch(**data)


class MLP(nn.Sequential):
    """nn.Sequential that runs its layers' ``forward`` directly: these layers carry no hooks, and
    the per-call module machinery costs as much as the layers themselves on small graphs."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self:
            x = layer.forward(x)
        return x


def mlp(dims: list[int], norm: str) -> MLP:
    """Linear layers; every hidden one followed by [LayerNorm +] ReLU, the last one linear."""
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            if norm == "layer":
                layers.append(nn.LayerNorm(dims[i + 1]))
            layers.append(nn.ReLU())
    return MLP(*layers)


def masked_softmax(logits: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Softmax over the last dim among ``mask`` (None: all); all-masked rows give zero weights."""
    if mask is None:
        return torch.softmax(logits, dim=-1)
    return torch.softmax(logits.masked_fill(~mask, NEG), dim=-1) * mask


def dense_or(mask: torch.Tensor) -> torch.Tensor | None:
    """None when every entry is set (one unpadded graph): the ops then skip all masking."""
    return None if bool(mask.all()) else mask


def keep_padding(new: torch.Tensor, old: torch.Tensor, update: torch.Tensor | None) -> torch.Tensor:
    """``new`` where ``update`` (B, n) holds, else ``old``: padding stays zero, nodes without
    neighbours stay as they were."""
    return new if update is None else torch.where(update[..., None], new, old)


class IntraAttention(nn.Module):
    """Multi-head attention within each node set; one module per block, shared by the sets (the
    node type is part of the features). q/k/v are three 32-32 projections, run as one 32-96."""

    def __init__(self, dim: int, heads: int, norm: str):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.f_node = mlp([2 * dim, 2 * dim, dim], norm)

    def forward(self, x: torch.Tensor, spans: list[tuple[int, int]], keys: list, mask_all) -> torch.Tensor:
        """``x`` (B, N, D): the sets side by side at ``spans``; per set a (B, 1, 1, n) mask of the
        keys to attend to (None: all); ``mask_all`` (B, N) real nodes or None (all)."""
        b, _, d = x.shape
        h = self.heads
        qkv = self.qkv(x)
        messages = []
        for (lo, hi), key_mask in zip(spans, keys):
            n = hi - lo
            # (B, n, 3, H, d/H) -> three (B, H, n, d/H)
            q, k, v = qkv[:, lo:hi].reshape(b, n, 3, h, d // h).permute(2, 0, 3, 1, 4)
            out = nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=key_mask)
            messages.append(out.transpose(1, 2).reshape(b, n, d))
        message = torch.cat(messages, dim=1) if len(messages) > 1 else messages[0]
        return keep_padding(x + self.f_node(torch.cat([x, message], dim=-1)), x, mask_all)


@dataclass(frozen=True)
class DistanceCoefficients:
    """The weight-only part of one cross graph's distance embedding in reduced form:
    emb(d) = ``weight`` @ features(d) + ``bias`` with features(d) = [relu(``offset`` + ``slope`` d)
    for the m units that switch inside the distance range, then d itself]."""

    offset: torch.Tensor  # (m + 1,): b1 of the switching units, then 0
    slope: torch.Tensor  # (m + 1,): w1 of the switching units, then 1
    weight: torch.Tensor  # (dim, m + 1)
    bias: torch.Tensor  # (dim,)


class DistanceEmbedding(nn.Module):
    """emb(d) = W2 relu(w1 d + b1) + b2 (1-32-32), one per cross graph, shared by its blocks.

    Edge distances are normalised into [0, dist_clip], and on that range a hidden unit whose kink
    -b1_i / w1_i lies outside is either off everywhere (dropped) or on everywhere (linear in d,
    so all of them together make one column of W2-weighted slopes). Only the m units that switch
    inside the range need a ReLU per edge, so the per-edge product of the embedding with the edge
    projection (``InterAttention.logits``) is m + 1 wide instead of 32. It is the same function on
    the range, with the same gradients.
    """

    def __init__(self, dim: int, clip: float):
        super().__init__()
        self.clip = float(clip)
        self.l1 = nn.Linear(1, dim)
        self.l2 = nn.Linear(dim, dim)

    def coefficients(self) -> DistanceCoefficients:
        w1, b1, w2 = self.l1.weight[:, 0], self.l1.bias, self.l2.weight
        with torch.no_grad():
            on_at_0, on_at_clip = b1 > 0, w1 * self.clip + b1 > 0
            switching = torch.nonzero(on_at_0 != on_at_clip)[:, 0]
            always_on = (on_at_0 & on_at_clip).to(w1.dtype)
        one, zero = w1.new_ones(1), w1.new_zeros(1)
        return DistanceCoefficients(
            offset=torch.cat([b1[switching], zero]),
            slope=torch.cat([w1[switching], one]),
            weight=torch.cat([w2[:, switching], (w2 @ (always_on * w1))[:, None]], dim=1),
            bias=torch.addmv(self.l2.bias, w2, always_on * b1),
        )

    @staticmethod
    def features(d: torch.Tensor, coeffs: DistanceCoefficients) -> torch.Tensor:
        """(B, na, nb, m + 1) for ``d`` (B, na, nb) in [0, clip] (``normalise_distance``; padding is 0)."""
        out = torch.addcmul(coeffs.offset, d[..., None], coeffs.slope)
        out[..., :-1].relu_()  # the last column is d itself
        return out


class EdgeLogits(torch.autograd.Function):
    """logit_ij = w . relu(a_i + b_j + features_ij @ proj) + c over every edge of a cross graph.

    The (B, na, nb, edge_hidden) hidden tensor is the largest of the network (frontiers x history
    goals), and the PPO update is mostly passes over it. Written out by hand, every pass after the
    first runs in place (autograd would allocate a fresh tensor for each: the broadcast sum, the
    GEMM's copy, g x w, the ReLU mask), and the backward reuses the saved activation as its own
    gradient buffer, so it may run only once (``once_differentiable``; PPO never runs it twice).
    """

    @staticmethod
    def compute(node_a, node_b, features, proj, w, c):
        """(logits, the ReLU output h, features as (edges, m + 1)): the forward, without autograd."""
        h = node_a[:, :, None, :] + node_b[:, None, :, :]
        shape = h.shape
        flat = features.reshape(-1, features.shape[-1])
        h = h.view(-1, shape[-1]).addmm_(flat, proj).relu_()
        return torch.addmv(c.expand(h.shape[0]), h, w).view(shape[:-1]), h, flat

    @staticmethod
    def forward(ctx, node_a, node_b, features, proj, w, c):
        logits, h, flat = EdgeLogits.compute(node_a, node_b, features, proj, w, c)
        if any(ctx.needs_input_grad):
            ctx.save_for_backward(h, flat, proj, w)
            ctx.shapes = ((*node_a.shape[:2], *node_b.shape[1:]), features.shape)  # h as (B, na, nb, hidden)
        return logits

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        h, flat, proj, w = ctx.saved_tensors
        shape, feature_shape = ctx.shapes
        g = grad.reshape(-1)
        grad_w = h.T @ g if ctx.needs_input_grad[4] else None
        grad_c = g.sum() if ctx.needs_input_grad[5] else None
        # d logit / d pre-activation = w where the unit is on: the ReLU output's sign is that mask.
        gh = h.sign_().mul_(w).mul_(g[:, None])
        gh4 = gh.view(shape)
        grad_a = gh4.sum(dim=2) if ctx.needs_input_grad[0] else None
        grad_b = gh4.sum(dim=1) if ctx.needs_input_grad[1] else None
        grad_features = (gh @ proj.T).view(feature_shape) if ctx.needs_input_grad[2] else None
        grad_proj = flat.T @ gh if ctx.needs_input_grad[3] else None
        return grad_a, grad_b, grad_features, grad_proj, grad_w, grad_c


class InterAttention(nn.Module):
    """Attention across one bipartite graph (A, B) with geodesic edge inputs.

    f_edge([q_i, k_j, emb(d_ij)]) = w . relu(W [q_i; k_j; emb(d_ij)] + c) + c' (96-32-1), with the
    first layer applied per part so that no (A x B x 96) concatenation is built. f_edge and the
    distance embedding run on every edge, so they carry no LayerNorm (it would cost more than the
    rest of the network on 300 x 100 edges). q/k/v: 32-32 each, run as one 32-96 projection.
    """

    def __init__(self, dim: int, edge_hidden: int, dist_embed: int, norm: str):
        super().__init__()
        self.qkv = nn.Linear(dim, 3 * dim)
        self.edge_q = nn.Linear(dim, edge_hidden)
        self.edge_k = nn.Linear(dim, edge_hidden, bias=False)
        self.edge_d = nn.Linear(dist_embed, edge_hidden, bias=False)
        self.edge_out = nn.Linear(edge_hidden, 1)
        self.f_node = mlp([2 * dim, 2 * dim, dim], norm)

    def terms(self, coeffs: DistanceCoefficients) -> "EdgeTerms":
        """This op's weight-only tensors with the distance embedding ``coeffs`` of its graph."""
        d = self.qkv.in_features
        w, bias = self.qkv.weight, self.qkv.bias
        out = self.edge_out
        return EdgeTerms(
            node_bias=self.edge_d(coeffs.bias),  # W_d emb(d) = W_d weight features + W_d bias
            proj=(self.edge_d.weight @ coeffs.weight).T,
            out_w=out.weight[0],
            out_b=out.bias[0],
            q_w=w[:d], q_b=bias[:d], k_w=w[d : 2 * d], k_b=bias[d : 2 * d], kv_w=w[d:], kv_b=bias[d:],
        )

    def logits(self, q, k, features: torch.Tensor, terms: "EdgeTerms") -> torch.Tensor:
        """(B, na, nb) edge logits for receivers with queries ``q`` and senders with keys ``k``;
        ``features`` (B, na, nb, m + 1) the reduced distance features of those edges."""
        t = terms
        # Functional calls on the modules' weights: the same ops without nn.Module's call path.
        node_a = nn.functional.linear(q, self.edge_q.weight, self.edge_q.bias) + t.node_bias
        args = (node_a, nn.functional.linear(k, self.edge_k.weight), features, t.proj, t.out_w, t.out_b)
        if torch.is_grad_enabled():
            return EdgeLogits.apply(*args)
        return EdgeLogits.compute(*args)[0]  # inference: skip the autograd.Function machinery

    def forward(self, xa, xb, features, terms: "EdgeTerms", pair, upd_a, upd_b=None, both=True, logits_only=False):
        """New (xa, xb) and the A->B edge logits (B, na, nb).

        ``features`` (B, na, nb, m + 1) the edges' reduced distance features and ``terms`` this
        op's weight-only tensors (``terms()``); ``pair`` (B, na, nb) real edges or None (all);
        ``upd_a`` / ``upd_b`` (B, n) the nodes that have a neighbour (the others keep their
        features) or None (all). ``both=False``: only A is updated (from B); ``logits_only``:
        nothing is.
        """
        na = xa.shape[1]
        d = xa.shape[2]
        t = terms
        if logits_only:  # A's queries and B's keys are all the logits need
            qa = nn.functional.linear(xa, t.q_w, t.q_b)
            kb = nn.functional.linear(xb, t.k_w, t.k_b)
            return xa, xb, self.logits(qa, kb, features, t)
        if both:
            q, k, v = self.qkv(torch.cat([xa, xb], dim=1)).split(d, dim=-1)
            qa, ka, va, qb, kb, vb = q[:, :na], k[:, :na], v[:, :na], q[:, na:], k[:, na:], v[:, na:]
        else:
            qa = nn.functional.linear(xa, t.q_w, t.q_b)
            kb, vb = nn.functional.linear(xb, t.kv_w, t.kv_b).split(d, dim=-1)
        logits_ab = self.logits(qa, kb, features, t)
        msg_a = masked_softmax(logits_ab, pair) @ vb
        if not both:
            return keep_padding(xa + self.f_node(torch.cat([xa, msg_a], -1)), xa, upd_a), xb, logits_ab
        pair_t = None if pair is None else pair.transpose(1, 2)
        msg_b = masked_softmax(self.logits(qb, ka, features.transpose(1, 2), t), pair_t) @ va
        x = torch.cat([xa, xb], dim=1)
        new = x + self.f_node(torch.cat([x, torch.cat([msg_a, msg_b], dim=1)], -1))
        new_a = keep_padding(new[:, :na], xa, upd_a)
        new_b = keep_padding(new[:, na:], xb, upd_b)
        return new_a, new_b, logits_ab


@dataclass(frozen=True)
class EdgeTerms:
    """One inter op's weight-only tensors for its edge logits and q / k / v slices: the same in
    every forward until the weights change, so inference computes them once (``MGNN.weight_terms``)."""

    node_bias: torch.Tensor  # (edge_hidden,): W_d applied to the distance embedding's bias
    proj: torch.Tensor  # (m + 1, edge_hidden): W_d applied to the reduced embedding's weight
    out_w: torch.Tensor
    out_b: torch.Tensor
    q_w: torch.Tensor
    q_b: torch.Tensor
    k_w: torch.Tensor
    k_b: torch.Tensor
    kv_w: torch.Tensor
    kv_b: torch.Tensor


class MGNN(nn.Module):
    def __init__(self, arch: Arch):
        super().__init__()
        self.arch = arch
        d = arch.hidden
        in_dim = 2 + (len(SETS) if arch.type_encoding == "onehot" else 1)
        self.f_init = mlp([in_dim, *arch.init_dims, d], arch.norm)
        self.intra = nn.ModuleList(IntraAttention(d, arch.heads, arch.norm) for _ in range(arch.blocks))

        def inter():
            return nn.ModuleList(
                InterAttention(d, arch.edge_hidden, arch.dist_embed, arch.norm) for _ in range(arch.blocks)
            )

        self.rf, self.rw, self.fg = inter(), inter(), inter()
        self.emb_rf = DistanceEmbedding(arch.dist_embed, arch.dist_clip)
        self.emb_rw = DistanceEmbedding(arch.dist_embed, arch.dist_clip)
        self.emb_fg = DistanceEmbedding(arch.dist_embed, arch.dist_clip)
        # The parameters the computed weight terms are made of (the other terms are views of
        # parameters, which see every in-place change); walking .parameters() instead would cost
        # more than the terms themselves on small graphs.
        self._term_params = [
            p for _, emb, ops in self._cross_graphs() for p in (*emb.parameters(), *(op.edge_d.weight for op in ops))
        ]
        self._terms_cache: tuple | None = None

    def weight_terms(self) -> tuple[dict[str, DistanceCoefficients], dict[str, list[EdgeTerms]]]:
        """Per cross graph (rf, rw, fg): its embedding's coefficients and each block's edge terms.

        They depend on the weights alone, so without autograd they are computed once and kept
        until a parameter changes: every in-place update (optimizer step, load_state_dict) bumps
        the parameter's version counter. With autograd on they are rebuilt every forward, so that
        gradients flow through them."""
        if torch.is_grad_enabled():
            return self._compute_weight_terms()
        key = tuple((p.data_ptr(), p._version) for p in self._term_params)
        if self._terms_cache is None or self._terms_cache[0] != key:
            self._terms_cache = (key, self._compute_weight_terms())
        return self._terms_cache[1]

    def _cross_graphs(self):
        """(name, distance embedding, inter op per block) of each cross graph."""
        return (("rf", self.emb_rf, self.rf), ("rw", self.emb_rw, self.rw), ("fg", self.emb_fg, self.fg))

    def _compute_weight_terms(self):
        coeffs = {g: emb.coefficients() for g, emb, _ in self._cross_graphs()}
        terms = {g: [op.terms(coeffs[g]) for op in ops] for g, _, ops in self._cross_graphs()}
        return coeffs, terms

    def _inputs(self, batch: GraphBatch, sets: list[str]) -> torch.Tensor:
        """(B, N, 2 + type) raw node inputs, the sets side by side."""
        parts = []
        for s in sets:
            xy = batch.xy[s]
            index = SETS.index(s)
            if self.arch.type_encoding == "onehot":
                flag = xy.new_zeros((*xy.shape[:-1], len(SETS)))
                flag[..., index] = 1.0
            else:
                flag = xy.new_full((*xy.shape[:-1], 1), index / (len(SETS) - 1))
            parts.append(torch.cat([xy, flag], dim=-1))
        return torch.cat(parts, dim=1)

    def forward(self, batch: GraphBatch) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """Final node features per set and the (B, Nr, Nf) robot->frontier affinity logits.

        Robot <-> frontier updates both sets; the history cross graphs pass messages from the
        history nodes to the robots / frontiers only (history nodes are memory, updated by their
        own intra op), which halves the cost of the largest graph (frontiers x history goals).
        """
        history = self.arch.history
        full_last = self.arch.affinity == "correlation"
        use_w = history and batch.xy["w"].shape[1] > 0
        use_g = history and batch.xy["g"].shape[1] > 0
        sets = [s for s, on in (("r", True), ("f", True), ("w", use_w), ("g", use_g)) if on]
        sizes = [batch.xy[s].shape[1] for s in sets]
        offsets = [0]
        for n in sizes:
            offsets.append(offsets[-1] + n)
        spans = list(zip(offsets[:-1], offsets[1:]))
        m_all = torch.cat([batch.mask[s] for s in sets], dim=1)
        mask_all = dense_or(m_all)
        keys = []
        for s in sets:
            m = batch.mask[s]
            # Padded queries attend to the real keys (their output is dropped); a graph with none
            # of this set attends to its padding, so that no row is empty (SDPA gives NaN there).
            keys.append(None if bool(m.all()) else (m | ~m.any(dim=1, keepdim=True))[:, None, None, :])

        feats = self.f_init(self._inputs(batch, sets))
        x_all = feats if mask_all is None else torch.where(m_all[..., None], feats, torch.zeros_like(feats))
        x = {s: x_all[:, lo:hi] for s, (lo, hi) in zip(sets, spans)}

        cross = self.arch.blocks > 1 or full_last  # whether any full inter op runs
        m_rf = dense_or(batch.m_rf)
        has_r = None if m_rf is None else batch.m_rf.any(dim=2)
        has_f = None if m_rf is None else batch.m_rf.any(dim=1)
        coeffs, terms = self.weight_terms()
        edges_rf = DistanceEmbedding.features(batch.d_rf, coeffs["rf"])
        if use_w and cross:
            edges_rw, m_rw = DistanceEmbedding.features(batch.d_rw, coeffs["rw"]), dense_or(batch.m_rw)
            has_rw = None if m_rw is None else batch.m_rw.any(dim=2)
        if use_g and cross:
            edges_fg, m_fg = DistanceEmbedding.features(batch.d_fg, coeffs["fg"]), dense_or(batch.m_fg)
            has_fg = None if m_fg is None else batch.m_fg.any(dim=2)
        # The last block (unless the correlation ablation reads its final features) only feeds the
        # robot->frontier logits, and intra ops never mix sets, so it runs on the first two sets
        # (robots, frontiers) alone.
        affinity = None
        for b in range(self.arch.blocks):
            lean = b == self.arch.blocks - 1 and not full_last
            n = 2 if lean else len(sets)
            block_mask = mask_all if mask_all is None or not lean else dense_or(m_all[:, : offsets[n]])
            x_all = self.intra[b](torch.cat([x[s] for s in sets[:n]], dim=1), spans[:n], keys[:n], block_mask)
            x.update({s: x_all[:, lo:hi] for s, (lo, hi) in zip(sets[:n], spans)})
            rf = self.rf[b]
            if lean:
                # Nothing after these logits can change the output.
                _, _, affinity = rf(x["r"], x["f"], edges_rf, terms["rf"][b], m_rf, None, logits_only=True)
                break
            x["r"], x["f"], affinity = rf(x["r"], x["f"], edges_rf, terms["rf"][b], m_rf, has_r, has_f)
            if use_w:
                x["r"], _, _ = self.rw[b](x["r"], x["w"], edges_rw, terms["rw"][b], m_rw, has_rw, both=False)
            if use_g:
                x["f"], _, _ = self.fg[b](x["f"], x["g"], edges_fg, terms["fg"][b], m_fg, has_fg, both=False)
        if full_last:
            affinity = x["r"] @ x["f"].transpose(1, 2) / math.sqrt(self.arch.hidden)
        return x, affinity


def log_sinkhorn(
    scores: torch.Tensor,
    pair: torch.Tensor,
    row_mask: torch.Tensor,
    col_mask: torch.Tensor,
    dustbin: torch.Tensor,
    iters: int,
) -> torch.Tensor:
    """(B, n+1, m+1) log assignment with a dustbin row and column (SuperGlue's optimal transport).

    Each real row and column carries mass 1, the dustbin row the number of real columns and the
    dustbin column the number of real rows; the result is scaled so that real rows / columns sum to
    1 at convergence. Masked pairs and padding get ``NEG``; padded rows and columns take no part.
    """
    b, n, m = scores.shape
    alpha = dustbin.to(scores.dtype).reshape(1, 1, 1)
    z = torch.cat(
        [torch.cat([scores, alpha.expand(b, n, 1)], dim=2), torch.cat([alpha.expand(b, 1, m), alpha.expand(b, 1, 1)], dim=2)],
        dim=1,
    )
    ones = row_mask.new_ones((b, 1))
    rv = torch.cat([row_mask, ones], dim=1)
    cv = torch.cat([col_mask, ones], dim=1)
    valid = rv[:, :, None] & cv[:, None, :]
    valid[:, :n, :m] &= pair
    z = z.masked_fill(~valid, NEG)

    nr = row_mask.sum(dim=1).to(scores.dtype)
    nc = col_mask.sum(dim=1).to(scores.dtype)
    norm = -torch.log(nr + nc)  # (B,)
    log_mu = torch.cat([norm[:, None].expand(b, n), (torch.log(nc.clamp(min=1)) + norm)[:, None]], dim=1)
    log_nu = torch.cat([norm[:, None].expand(b, m), (torch.log(nr.clamp(min=1)) + norm)[:, None]], dim=1)
    u = torch.zeros_like(log_mu)
    v = torch.zeros_like(log_nu)
    padded = not (bool(row_mask.all()) and bool(col_mask.all()))  # else the masking is a no-op
    for _ in range(iters):
        u = log_mu - torch.logsumexp(z + v[:, None, :], dim=2)
        if padded:
            u = torch.where(rv, u, torch.zeros_like(u))
        v = log_nu - torch.logsumexp(z + u[:, :, None], dim=1)
        if padded:
            v = torch.where(cv, v, torch.zeros_like(v))
    out = z + u[:, :, None] + v[:, None, :] - norm[:, None, None]
    return out.masked_fill(~valid, NEG)


class Actor(nn.Module):
    """mGNN (or a fixed affinity) + Sinkhorn: the policy over frontier nodes for every robot."""

    def __init__(self, arch: Arch, sinkhorn_iters: int, dustbin_init: float):
        super().__init__()
        if arch.history_max_nodes is None:  # a model is always saved with the cap it learns on
            raise ValueError("Arch.history_max_nodes is unresolved (actor_from_cfg / check_arch resolve it)")
        self.arch = arch
        self.sinkhorn_iters = int(sinkhorn_iters)
        self.mgnn = MGNN(arch) if arch.affinity != "geodesic" else None
        self.dustbin = nn.Parameter(torch.tensor(float(dustbin_init)))

    def affinity(self, batch: GraphBatch) -> torch.Tensor:
        if self.mgnn is None:
            return -batch.d_rf
        return self.mgnn(batch)[1]

    def log_assignment(self, batch: GraphBatch) -> torch.Tensor:
        """(B, Nr, Nf) log Sinkhorn output, dustbin dropped; ``NEG`` where masked or padded."""
        scores = self.affinity(batch) * self.arch.sinkhorn_scale
        full = log_sinkhorn(scores, batch.m_rf, batch.mask["r"], batch.mask["f"], self.dustbin, self.sinkhorn_iters)
        return full[:, :-1, :-1]

    def row_log_probs(self, batch: GraphBatch, log_p: torch.Tensor | None = None) -> torch.Tensor:
        """(B, Nr, Nf) each robot's categorical over the frontiers it can reach (its Sinkhorn row,
        renormalised without the dustbin)."""
        log_p = self.log_assignment(batch) if log_p is None else log_p
        return torch.log_softmax(log_p.masked_fill(~batch.m_rf, NEG), dim=-1)

    def evaluate(self, batch: GraphBatch, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint log-prob (sum over robots with an action, ``actions`` -1 = none) and entropy (B,)."""
        logp = self.row_log_probs(batch)
        acting = actions >= 0
        chosen = logp.gather(2, actions.clamp(min=0)[..., None]).squeeze(-1)
        log_prob = (chosen * acting).sum(dim=1)
        p = logp.exp() * batch.m_rf
        row_entropy = -(p * logp.masked_fill(~batch.m_rf, 0.0)).sum(dim=2)
        has_row = batch.m_rf.any(dim=2)
        entropy = (row_entropy * has_row).sum(dim=1)
        return log_prob, entropy
