"""Generated kernels of ``orientation_rate``: the tilt, zero-rate and heading rows. Do not edit.

Regenerate with ``python orientation_estimator/core/codegen.py``. ``P`` is the packed upper
triangle of the 9×9 covariance over ``[δθ_w, δω, δb_g]``, ``D`` the error-state correction.
"""


def tilt(P, D, ys, r):
    (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16, p17, p18, p19, p20,
     p21, p22, p23, p24, p25, p26, p27, p28, p29, p30, p31, p32, p33, p34, p35, p36, p37, p38, p39,
     p40, p41, p42, p43, p44,) = P
    (d0, d1, d2, d3, d4, d5, d6, d7, d8,) = D
    (y0, y1,) = ys
    h0 = p0
    h1 = p1
    h2 = p2
    h3 = p3
    h4 = p4
    h5 = p5
    h6 = p6
    h7 = p7
    h8 = p8
    w = 1.0 / (h0 + r)
    e = (y0 - d0) * w
    (g0, g1, g2, g3, g4, g5, g6, g7, g8,) = (h0 * w, h1 * w, h2 * w, h3 * w, h4 * w, h5 * w,
                                             h6 * w, h7 * w, h8 * w,)
    p0 -= g0 * h0
    p1 -= g0 * h1
    p2 -= g0 * h2
    p3 -= g0 * h3
    p4 -= g0 * h4
    p5 -= g0 * h5
    p6 -= g0 * h6
    p7 -= g0 * h7
    p8 -= g0 * h8
    p9 -= g1 * h1
    p10 -= g1 * h2
    p11 -= g1 * h3
    p12 -= g1 * h4
    p13 -= g1 * h5
    p14 -= g1 * h6
    p15 -= g1 * h7
    p16 -= g1 * h8
    p17 -= g2 * h2
    p18 -= g2 * h3
    p19 -= g2 * h4
    p20 -= g2 * h5
    p21 -= g2 * h6
    p22 -= g2 * h7
    p23 -= g2 * h8
    p24 -= g3 * h3
    p25 -= g3 * h4
    p26 -= g3 * h5
    p27 -= g3 * h6
    p28 -= g3 * h7
    p29 -= g3 * h8
    p30 -= g4 * h4
    p31 -= g4 * h5
    p32 -= g4 * h6
    p33 -= g4 * h7
    p34 -= g4 * h8
    p35 -= g5 * h5
    p36 -= g5 * h6
    p37 -= g5 * h7
    p38 -= g5 * h8
    p39 -= g6 * h6
    p40 -= g6 * h7
    p41 -= g6 * h8
    p42 -= g7 * h7
    p43 -= g7 * h8
    p44 -= g8 * h8
    (d0, d1, d2, d3, d4, d5, d6, d7, d8,) = (d0 + h0 * e, d1 + h1 * e, d2 + h2 * e, d3 + h3 * e,
                                             d4 + h4 * e, d5 + h5 * e, d6 + h6 * e, d7 + h7 * e,
                                             d8 + h8 * e,)
    h0 = p1
    h1 = p9
    h2 = p10
    h3 = p11
    h4 = p12
    h5 = p13
    h6 = p14
    h7 = p15
    h8 = p16
    w = 1.0 / (h1 + r)
    e = (y1 - d1) * w
    (g0, g1, g2, g3, g4, g5, g6, g7, g8,) = (h0 * w, h1 * w, h2 * w, h3 * w, h4 * w, h5 * w,
                                             h6 * w, h7 * w, h8 * w,)
    p0 -= g0 * h0
    p1 -= g0 * h1
    p2 -= g0 * h2
    p3 -= g0 * h3
    p4 -= g0 * h4
    p5 -= g0 * h5
    p6 -= g0 * h6
    p7 -= g0 * h7
    p8 -= g0 * h8
    p9 -= g1 * h1
    p10 -= g1 * h2
    p11 -= g1 * h3
    p12 -= g1 * h4
    p13 -= g1 * h5
    p14 -= g1 * h6
    p15 -= g1 * h7
    p16 -= g1 * h8
    p17 -= g2 * h2
    p18 -= g2 * h3
    p19 -= g2 * h4
    p20 -= g2 * h5
    p21 -= g2 * h6
    p22 -= g2 * h7
    p23 -= g2 * h8
    p24 -= g3 * h3
    p25 -= g3 * h4
    p26 -= g3 * h5
    p27 -= g3 * h6
    p28 -= g3 * h7
    p29 -= g3 * h8
    p30 -= g4 * h4
    p31 -= g4 * h5
    p32 -= g4 * h6
    p33 -= g4 * h7
    p34 -= g4 * h8
    p35 -= g5 * h5
    p36 -= g5 * h6
    p37 -= g5 * h7
    p38 -= g5 * h8
    p39 -= g6 * h6
    p40 -= g6 * h7
    p41 -= g6 * h8
    p42 -= g7 * h7
    p43 -= g7 * h8
    p44 -= g8 * h8
    (d0, d1, d2, d3, d4, d5, d6, d7, d8,) = (d0 + h0 * e, d1 + h1 * e, d2 + h2 * e, d3 + h3 * e,
                                             d4 + h4 * e, d5 + h5 * e, d6 + h6 * e, d7 + h7 * e,
                                             d8 + h8 * e,)
    P = (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16, p17, p18, p19,
         p20, p21, p22, p23, p24, p25, p26, p27, p28, p29, p30, p31, p32, p33, p34, p35, p36, p37,
         p38, p39, p40, p41, p42, p43, p44,)
    D = (d0, d1, d2, d3, d4, d5, d6, d7, d8,)
    return P, D


def still(P, D, ys, r):
    (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16, p17, p18, p19, p20,
     p21, p22, p23, p24, p25, p26, p27, p28, p29, p30, p31, p32, p33, p34, p35, p36, p37, p38, p39,
     p40, p41, p42, p43, p44,) = P
    (d0, d1, d2, d3, d4, d5, d6, d7, d8,) = D
    (y0, y1, y2,) = ys
    h0 = p3
    h1 = p11
    h2 = p18
    h3 = p24
    h4 = p25
    h5 = p26
    h6 = p27
    h7 = p28
    h8 = p29
    w = 1.0 / (h3 + r)
    e = (y0 - d3) * w
    (g0, g1, g2, g3, g4, g5, g6, g7, g8,) = (h0 * w, h1 * w, h2 * w, h3 * w, h4 * w, h5 * w,
                                             h6 * w, h7 * w, h8 * w,)
    p0 -= g0 * h0
    p1 -= g0 * h1
    p2 -= g0 * h2
    p3 -= g0 * h3
    p4 -= g0 * h4
    p5 -= g0 * h5
    p6 -= g0 * h6
    p7 -= g0 * h7
    p8 -= g0 * h8
    p9 -= g1 * h1
    p10 -= g1 * h2
    p11 -= g1 * h3
    p12 -= g1 * h4
    p13 -= g1 * h5
    p14 -= g1 * h6
    p15 -= g1 * h7
    p16 -= g1 * h8
    p17 -= g2 * h2
    p18 -= g2 * h3
    p19 -= g2 * h4
    p20 -= g2 * h5
    p21 -= g2 * h6
    p22 -= g2 * h7
    p23 -= g2 * h8
    p24 -= g3 * h3
    p25 -= g3 * h4
    p26 -= g3 * h5
    p27 -= g3 * h6
    p28 -= g3 * h7
    p29 -= g3 * h8
    p30 -= g4 * h4
    p31 -= g4 * h5
    p32 -= g4 * h6
    p33 -= g4 * h7
    p34 -= g4 * h8
    p35 -= g5 * h5
    p36 -= g5 * h6
    p37 -= g5 * h7
    p38 -= g5 * h8
    p39 -= g6 * h6
    p40 -= g6 * h7
    p41 -= g6 * h8
    p42 -= g7 * h7
    p43 -= g7 * h8
    p44 -= g8 * h8
    (d0, d1, d2, d3, d4, d5, d6, d7, d8,) = (d0 + h0 * e, d1 + h1 * e, d2 + h2 * e, d3 + h3 * e,
                                             d4 + h4 * e, d5 + h5 * e, d6 + h6 * e, d7 + h7 * e,
                                             d8 + h8 * e,)
    h0 = p4
    h1 = p12
    h2 = p19
    h3 = p25
    h4 = p30
    h5 = p31
    h6 = p32
    h7 = p33
    h8 = p34
    w = 1.0 / (h4 + r)
    e = (y1 - d4) * w
    (g0, g1, g2, g3, g4, g5, g6, g7, g8,) = (h0 * w, h1 * w, h2 * w, h3 * w, h4 * w, h5 * w,
                                             h6 * w, h7 * w, h8 * w,)
    p0 -= g0 * h0
    p1 -= g0 * h1
    p2 -= g0 * h2
    p3 -= g0 * h3
    p4 -= g0 * h4
    p5 -= g0 * h5
    p6 -= g0 * h6
    p7 -= g0 * h7
    p8 -= g0 * h8
    p9 -= g1 * h1
    p10 -= g1 * h2
    p11 -= g1 * h3
    p12 -= g1 * h4
    p13 -= g1 * h5
    p14 -= g1 * h6
    p15 -= g1 * h7
    p16 -= g1 * h8
    p17 -= g2 * h2
    p18 -= g2 * h3
    p19 -= g2 * h4
    p20 -= g2 * h5
    p21 -= g2 * h6
    p22 -= g2 * h7
    p23 -= g2 * h8
    p24 -= g3 * h3
    p25 -= g3 * h4
    p26 -= g3 * h5
    p27 -= g3 * h6
    p28 -= g3 * h7
    p29 -= g3 * h8
    p30 -= g4 * h4
    p31 -= g4 * h5
    p32 -= g4 * h6
    p33 -= g4 * h7
    p34 -= g4 * h8
    p35 -= g5 * h5
    p36 -= g5 * h6
    p37 -= g5 * h7
    p38 -= g5 * h8
    p39 -= g6 * h6
    p40 -= g6 * h7
    p41 -= g6 * h8
    p42 -= g7 * h7
    p43 -= g7 * h8
    p44 -= g8 * h8
    (d0, d1, d2, d3, d4, d5, d6, d7, d8,) = (d0 + h0 * e, d1 + h1 * e, d2 + h2 * e, d3 + h3 * e,
                                             d4 + h4 * e, d5 + h5 * e, d6 + h6 * e, d7 + h7 * e,
                                             d8 + h8 * e,)
    h0 = p5
    h1 = p13
    h2 = p20
    h3 = p26
    h4 = p31
    h5 = p35
    h6 = p36
    h7 = p37
    h8 = p38
    w = 1.0 / (h5 + r)
    e = (y2 - d5) * w
    (g0, g1, g2, g3, g4, g5, g6, g7, g8,) = (h0 * w, h1 * w, h2 * w, h3 * w, h4 * w, h5 * w,
                                             h6 * w, h7 * w, h8 * w,)
    p0 -= g0 * h0
    p1 -= g0 * h1
    p2 -= g0 * h2
    p3 -= g0 * h3
    p4 -= g0 * h4
    p5 -= g0 * h5
    p6 -= g0 * h6
    p7 -= g0 * h7
    p8 -= g0 * h8
    p9 -= g1 * h1
    p10 -= g1 * h2
    p11 -= g1 * h3
    p12 -= g1 * h4
    p13 -= g1 * h5
    p14 -= g1 * h6
    p15 -= g1 * h7
    p16 -= g1 * h8
    p17 -= g2 * h2
    p18 -= g2 * h3
    p19 -= g2 * h4
    p20 -= g2 * h5
    p21 -= g2 * h6
    p22 -= g2 * h7
    p23 -= g2 * h8
    p24 -= g3 * h3
    p25 -= g3 * h4
    p26 -= g3 * h5
    p27 -= g3 * h6
    p28 -= g3 * h7
    p29 -= g3 * h8
    p30 -= g4 * h4
    p31 -= g4 * h5
    p32 -= g4 * h6
    p33 -= g4 * h7
    p34 -= g4 * h8
    p35 -= g5 * h5
    p36 -= g5 * h6
    p37 -= g5 * h7
    p38 -= g5 * h8
    p39 -= g6 * h6
    p40 -= g6 * h7
    p41 -= g6 * h8
    p42 -= g7 * h7
    p43 -= g7 * h8
    p44 -= g8 * h8
    (d0, d1, d2, d3, d4, d5, d6, d7, d8,) = (d0 + h0 * e, d1 + h1 * e, d2 + h2 * e, d3 + h3 * e,
                                             d4 + h4 * e, d5 + h5 * e, d6 + h6 * e, d7 + h7 * e,
                                             d8 + h8 * e,)
    P = (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16, p17, p18, p19,
         p20, p21, p22, p23, p24, p25, p26, p27, p28, p29, p30, p31, p32, p33, p34, p35, p36, p37,
         p38, p39, p40, p41, p42, p43, p44,)
    D = (d0, d1, d2, d3, d4, d5, d6, d7, d8,)
    return P, D


def heading_prior(P, jx, jy):
    (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16, p17, p18, p19, p20,
     p21, p22, p23, p24, p25, p26, p27, p28, p29, p30, p31, p32, p33, p34, p35, p36, p37, p38, p39,
     p40, p41, p42, p43, p44,) = P
    h0 = jx * p0 + jy * p1 + p2
    h1 = jx * p1 + jy * p9 + p10
    h2 = jx * p2 + jy * p10 + p17
    h3 = jx * p3 + jy * p11 + p18
    h4 = jx * p4 + jy * p12 + p19
    h5 = jx * p5 + jy * p13 + p20
    h6 = jx * p6 + jy * p14 + p21
    h7 = jx * p7 + jy * p15 + p22
    h8 = jx * p8 + jy * p16 + p23
    h = (h0, h1, h2, h3, h4, h5, h6, h7, h8,)
    return h, jx * h0 + jy * h1 + h2


def heading_fuse(P, h, w):
    (p0, p1, p2, p3, p4, p5, p6, p7, p8, p9, p10, p11, p12, p13, p14, p15, p16, p17, p18, p19, p20,
     p21, p22, p23, p24, p25, p26, p27, p28, p29, p30, p31, p32, p33, p34, p35, p36, p37, p38, p39,
     p40, p41, p42, p43, p44,) = P
    (h0, h1, h2, h3, h4, h5, h6, h7, h8,) = h
    g0 = h0 * w
    g1 = h1 * w
    g2 = h2 * w
    g3 = h3 * w
    g4 = h4 * w
    g5 = h5 * w
    g6 = h6 * w
    g7 = h7 * w
    g8 = h8 * w
    return (p0, p1, p2 - g0 * h2, p3 - g0 * h3, p4 - g0 * h4, p5 - g0 * h5, p6 - g0 * h6,
            p7 - g0 * h7, p8 - g0 * h8, p9, p10 - g1 * h2, p11 - g1 * h3, p12 - g1 * h4,
            p13 - g1 * h5, p14 - g1 * h6, p15 - g1 * h7, p16 - g1 * h8, p17 - g2 * h2,
            p18 - g2 * h3, p19 - g2 * h4, p20 - g2 * h5, p21 - g2 * h6, p22 - g2 * h7,
            p23 - g2 * h8, p24 - g3 * h3, p25 - g3 * h4, p26 - g3 * h5, p27 - g3 * h6,
            p28 - g3 * h7, p29 - g3 * h8, p30 - g4 * h4, p31 - g4 * h5, p32 - g4 * h6,
            p33 - g4 * h7, p34 - g4 * h8, p35 - g5 * h5, p36 - g5 * h6, p37 - g5 * h7,
            p38 - g5 * h8, p39 - g6 * h6, p40 - g6 * h7, p41 - g6 * h8, p42 - g7 * h7,
            p43 - g7 * h8, p44 - g8 * h8,)
