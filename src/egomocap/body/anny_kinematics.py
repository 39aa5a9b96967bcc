"""anny's forward kinematics reduced to the posed bones: the fast path's per-frame work.

anny's own forward kinematics (``anny.utils.kinematics.forward_kinematic``, 'local-ref' with
reference orientations) chains a 4x4 product through all 104 bones of every frame, although we
pose only 19 of them (``POSE_BONES``) and the root stays put. With the notation of anny's
docstring (rest pose ``P_c = [R_c | h_c]``, reference orientation ``U_c``, delta ``D_c``, posed pose
``W_c = W_p K_c``, ``K_c = [U_p^T D_c U_c | U_p^T q_c]``, ``q_c = A_p (h_c - h_p)``,
``A_p = U_p R_p^T``), a bone that is not posed has ``D_c = I``, so its ``K_c`` depends on the shape
alone. Hence, for any bone b whose nearest posed ancestor (or itself, or the root) is a:

    W_b = W_a G_b,     T_b = W_b P_b^-1 = W_a C_b,     C_b = G_b P_b^-1,

with ``G_b`` the product of the unposed ``K``'s between a and b (shape only), and a posed bone c
of parent p chains on the posed skeleton alone:

    W_c = W_a(p) [G_p.R U_p^T D_c U_c | G_p.R U_p^T q_c + G_p.t].

A point that is a fixed combination of skinned rest points, ``x = sum_b T_b [q_b; s_b]``, is then
``sum_a W_a [Q_a; s_a]`` with ``Q_a = sum_{b in a} C_b [q_b; s_b]``: everything that depends on the
pose goes through 20 transforms. The shape-dependent part runs once per shape (once per
iteration when the shape is shared across frames, per frame in the data stage).
``tests/test_body_anny.py`` checks this against anny's full mesh to 1e-5.
"""

from __future__ import annotations

from dataclasses import dataclass

import roma
import torch


@dataclass
class ShapeTerms:
    """What the posed chain needs from one or more shapes (leading axis Bs)."""

    m: torch.Tensor  # [Bs, P-1, 3]   posed c: W_c.t = W_a.R m_c + W_a.t (W_c.R = W_a.R M_c D_c U_c, M shape-free)
    C_R: torch.Tensor  # [Bs, N, 3, 3] skinning transform of bone b = W_a(b) C_b
    C_t: torch.Tensor  # [Bs, N, 3]
    G_t: torch.Tensor  # [Bs, N, 3]    head of bone b = W_a(b).R G_b.t + W_a(b).t


class ReducedKinematics(torch.nn.Module):
    """Forward kinematics of anny when only ``posed`` bones (indices) carry a rotation."""

    def __init__(self, model, posed: list[int]):
        super().__init__()
        parents = [int(p) for p in model.bone_parents]
        nb = len(parents)
        order = _topological(parents)
        self.posed = [0] + [b for b in order if b in set(posed) and b != 0]  # root first, parents first
        self.perm = [list(posed).index(b) for b in self.posed[1:]]  # input order -> chain order
        slot = {b: i for i, b in enumerate(self.posed)}
        anchor = [0] * nb  # the nearest posed ancestor (or self, or the root) of each bone
        for b in order:
            anchor[b] = b if b in slot else anchor[parents[b]]
        self.order = order
        self.parents = parents
        self.register_buffer("anchor_slot", torch.tensor([slot[anchor[b]] for b in range(nb)]))
        # posed bones: their parent's anchor slot, and their parent
        self.register_buffer("posed_idx", torch.tensor(self.posed))
        self.posed_parent_slot = [slot[anchor[parents[c]]] for c in self.posed]
        # the posed chain in levels (depth on the posed skeleton), for batched products
        depth = {0: 0}
        for c in self.posed[1:]:
            depth[c] = depth[self.posed[self.posed_parent_slot[slot[c]]]] + 1
        self.posed_levels = [[slot[c] for c in self.posed if depth[c] == d] for d in range(1, max(depth.values()) + 1)]
        # posed_frames appends level after level: where each slot lands, each level's parents there
        landed = [0] + [c for level in self.posed_levels for c in level]
        at = {c: i for i, c in enumerate(landed)}
        self._level_local = [torch.tensor(level) - 1 for level in self.posed_levels]
        self._level_parent_at = [torch.tensor([at[self.posed_parent_slot[c]] for c in level])
                                 for level in self.posed_levels]
        self._slot_at = torch.tensor([at[c] for c in range(len(self.posed))])
        U = model.reference_bone_orientations.double()
        self.register_buffer("U", U.float().to(model.template_bone_heads.dtype))
        self.register_buffer("parent_idx", torch.tensor([0] + parents[1:]))
        self._model = model
        # The rotation of every G is shape-free (identity at anchors, U_p^T U_b per unposed step),
        # and its translation is linear in the head offsets q: G_b.t = sum_c Z[b, c] q_c over the
        # unposed bones c on the path from b's anchor down to b, Z[b, c] = G_p(c).R U_p(c)^T.
        GR = torch.zeros(nb, 3, 3, dtype=torch.float64)
        Z = torch.zeros(nb, nb, 3, 3, dtype=torch.float64)
        for b in order:
            p = parents[b]
            if b in slot:
                GR[b] = torch.eye(3, dtype=torch.float64)
                continue
            GR[b] = GR[p] @ U[p].T @ U[b]
            if p not in slot:
                Z[b] = Z[p]
            Z[b, b] = GR[p] @ U[p].T
        dtype = model.template_bone_heads.dtype
        pc = self.posed[1:]
        pp = [parents[c] for c in pc]
        self.register_buffer("GR", GR.to(dtype))
        self.register_buffer("Z", Z.to(dtype))
        self.register_buffer("M", (GR[pp] @ U[pp].transpose(-1, -2)).to(dtype))  # [P-1, 3, 3]
        self.register_buffer("posed_parents", torch.tensor(pp))

    # -- shape ------------------------------------------------------------------------------
    def rest(self, coeffs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Rest orientations R [Bs, nb, 3, 3] and heads h [Bs, nb, 3] (anny's 'cached' rest model)."""
        m = self._model
        h = m.template_bone_heads + torch.einsum("ba,akd->bkd", coeffs, m.bone_heads_blendshapes)
        M = m.bone_template_orientation_matrices[None] + torch.einsum(
            "ba,akij->bkij", coeffs, m.bone_orientation_blendshapes)
        R = roma.special_procrustes(M)
        if m.root_identity_orientation:
            R = torch.cat([torch.eye(3, dtype=R.dtype).expand(R.shape[0], 1, 3, 3), R[:, 1:]], 1)
        return R, h

    def shape_terms(self, coeffs: torch.Tensor) -> ShapeTerms:
        R, h = self.rest(coeffs)
        Bs = h.shape[0]
        par = self.parent_idx
        A = self.U @ R.transpose(-1, -2)
        A = torch.cat([torch.eye(3, dtype=h.dtype).expand(Bs, 1, 3, 3), A[:, 1:]], 1)
        q = torch.einsum("bkij,bkj->bki", A[:, par], h - h[:, par])  # [Bs, nb, 3]
        Gt = torch.einsum("ncij,bcj->bni", self.Z, q)
        pc = self.posed_idx[1:]
        m = torch.einsum("nij,bnj->bni", self.M, q[:, pc]) + Gt[:, self.posed_parents]
        C_R = self.GR @ R.transpose(-1, -2)  # C_b = G_b P_b^-1
        C_t = Gt - torch.einsum("bnij,bnj->bni", C_R, h)
        return ShapeTerms(m=m, C_R=C_R, C_t=C_t, G_t=Gt)

    # -- pose -------------------------------------------------------------------------------
    def posed_frames(self, st: ShapeTerms, rot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """W of the root and posed bones: rot [B, P-1, 3, 3] in the order of the ``posed`` argument
        -> [B, P, 3, 3], [B, P, 3] in the order of ``self.posed`` (root first)."""
        B = rot.shape[0]
        rot = rot[:, self.perm]
        U = self.U.to(rot.dtype)[self.posed_idx[1:]]
        local_R = self.M @ rot @ U  # [B, P-1, 3, 3]
        local_t = st.m.expand(B, -1, -1)
        # root: W_0 = [U_0^T D_0 U_0 | 0] = I with D_0 = I (the root stays put; global_orient is applied outside);
        # then each level of the posed skeleton at once, on its parents in the levels before it
        WR = torch.eye(3, dtype=rot.dtype).expand(B, 1, 3, 3)
        Wt = rot.new_zeros(B, 1, 3)
        for li, par in zip(self._level_local, self._level_parent_at):
            PR, Pt = WR[:, par], Wt[:, par]
            WR = torch.cat([WR, PR @ local_R[:, li]], 1)
            Wt = torch.cat([Wt, torch.einsum("bnij,bnj->bni", PR, local_t[:, li]) + Pt], 1)
        return WR[:, self._slot_at], Wt[:, self._slot_at]

    def heads(self, st: ShapeTerms, WR: torch.Tensor, Wt: torch.Tensor, bones: torch.Tensor) -> torch.Tensor:
        """Posed heads of ``bones`` [n]: [B, n, 3]. A posed bone is its own anchor and its head
        that frame's origin (``G_b.t = 0``): only the others turn an offset."""
        a = self.anchor_slot[bones]
        out = Wt[:, a]
        off = torch.nonzero(self.posed_idx[a] != bones)[:, 0]
        if len(off):
            out = out.index_add(1, off, torch.einsum("bnij,bnj->bni", WR[:, a[off]], st.G_t[:, bones[off]]))
        return out

    def reduce_points(self, st: ShapeTerms, q: torch.Tensor, s: torch.Tensor, bones: torch.Tensor
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-anchor bases of points ``x_k = sum_j T_{bones[k, j]} [q_kj; s_kj]``.

        q [Bs, K, J, 3], s [K, J], bones [K, J] -> Q [Bs, K, P, 3], S [K, P].
        """
        CR, Ct = st.C_R[:, bones], st.C_t[:, bones]  # [Bs, K, J, ...]
        cq = torch.einsum("bkjil,bkjl->bkji", CR, q) + Ct * s[None, ..., None]
        onehot = torch.nn.functional.one_hot(self.anchor_slot[bones], len(self.posed)).to(q.dtype)  # [K, J, P]
        return torch.einsum("bkjd,kjp->bkpd", cq, onehot), torch.einsum("kj,kjp->kp", s, onehot)

    @staticmethod
    def apply(WR: torch.Tensor, Wt: torch.Tensor, Q: torch.Tensor, S: torch.Tensor) -> torch.Tensor:
        """x [B, K, 3] = sum_a W_a.R Q_ka + W_a.t S_ka."""
        if Q.shape[0] == 1:  # one shape for every frame
            rot = torch.einsum("bpij,kpj->bki", WR, Q[0])
        else:
            rot = torch.einsum("bpij,bkpj->bki", WR, Q)
        return rot + torch.einsum("bpi,kp->bki", Wt, S)


def _topological(parents: list[int]) -> list[int]:
    out, seen = [], set()

    def visit(b):
        if b in seen:
            return
        if b != 0 and parents[b] >= 0:
            visit(parents[b])
        seen.add(b)
        out.append(b)

    for b in range(len(parents)):
        visit(b)
    return out
