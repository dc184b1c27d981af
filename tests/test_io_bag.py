"""RealSense recordings (jaxhand.io.bag): files written by pyrealsense2 itself read back with the
right intrinsics, depth unit, timestamps and aligned colour; bad files and frames; tracked end to
end. Skipped without pyrealsense2 (the ``realsense`` extra)."""

import base64
import lzma

import numpy as np
import pytest

rs = pytest.importorskip("pyrealsense2", reason="the realsense extra (pyrealsense2) is absent")

from jaxhand.camera import KINECT_V1, Intrinsics  # noqa: E402
from jaxhand.io.bag import BagRecording, write_bag  # noqa: E402
from jaxhand.io.errors import RecordingError, RecordingWarning  # noqa: E402

INTR = Intrinsics(width=64, height=48, fx=100.25, fy=101.5, cx=31.75, cy=23.25,
                  depth_unit_mm=0.125)  # fmt: skip
STAMPS = [0.0, 0.0333, 0.0712, 0.1]  # s, not uniform: the reader takes the file's, not fps's


def _suffix(tmp_path) -> str:
    """The container the installed pyrealsense2 records: .bag up to 2.56, .db3 from 2.57."""
    try:
        write_bag(tmp_path / "probe.bag", np.zeros((1, 4, 4), np.uint16),
                  Intrinsics(width=4, height=4, fx=2.0, fy=2.0, cx=1.5, cy=1.5))  # fmt: skip
        return ".bag"
    except ValueError:
        return ".db3"


def _depth(n=4, intr=INTR):
    u = np.arange(intr.width)[None, :]
    d = np.zeros((n, intr.height, intr.width), np.uint16)
    for k in range(n):
        d[k] = 8000 + 80 * k + 8 * u  # (1000 + 10 k + u) mm at 0.125 mm per count
    d[:, 0, 0] = 0  # no data
    return d


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bag")
    path = tmp / f"synthetic{_suffix(tmp)}"
    return write_bag(path, _depth(), INTR, timestamps_s=STAMPS)


def test_intrinsics_units_and_timestamps_of_a_recorded_file(recorded):
    rec = BagRecording(recorded)
    assert rec.format == "bag" and len(rec) == len(STAMPS) and not rec.has_color
    assert rec.source_intrinsics == INTR  # the depth stream's fx, fy, ppx, ppy, size
    assert rec.depth_unit_mm == 0.125 and rec.intrinsics.depth_unit_mm == 1.0
    assert rec.intrinsics_source == "bag depth stream"
    np.testing.assert_allclose(rec.timestamps, STAMPS, atol=1e-9)
    assert rec.indices == [0, 1, 2, 3] and rec.device_frame_numbers == [0, 1, 2, 3]
    want = 1000.0 + np.arange(INTR.width, dtype=np.float32)
    for k, frame in enumerate(rec):
        assert frame.index == k and frame.timestamp == pytest.approx(STAMPS[k])
        assert frame.depth_mm.dtype == np.float32 and frame.depth_mm.shape == (48, 64)
        np.testing.assert_array_equal(frame.depth_mm[1], want + 10 * k)
        assert frame.depth_mm[0, 0] == 0 and frame.color is None and frame.flags == ()
    # random access, backwards too (the playback restarts)
    np.testing.assert_array_equal(rec[1].depth_mm, rec[-3].depth_mm)
    assert rec[3].depth_mm[1, 0] == 1030 and rec[0].depth_mm[1, 0] == 1000
    text = rec.summary()
    assert "format:       bag" in text and "0.125 mm per count" in text
    assert "1000..1063 mm" in text
    rec.close()
    assert rec[2].depth_mm[1, 0] == 1020  # reading again after close reopens the playback


def test_a_ros1_bag_written_by_pyrealsense2_2_56_reads(tmp_path):
    """A .bag (ROS 1) from pyrealsense2 2.56.5, the last to write them (write_bag, see FIXTURE),
    read with whatever pyrealsense2 is installed."""
    path = tmp_path / "written_by_2_56.bag"
    path.write_bytes(lzma.decompress(base64.b85decode("".join(FIXTURE))))
    rec = BagRecording(path)
    assert rec.source_intrinsics == Intrinsics(width=16, height=12, fx=20.5, fy=21.25, cx=7.75,
                                               cy=5.5, depth_unit_mm=0.125)  # fmt: skip
    np.testing.assert_allclose(rec.timestamps, [0.0, 0.0333, 0.0712], atol=1e-9)
    for k, frame in enumerate(rec):
        np.testing.assert_array_equal(frame.depth_mm[1], 1000 + 10 * k + np.arange(16))
        assert frame.depth_mm[0, 0] == 0


def test_colour_is_aligned_to_depth(tmp_path):
    """Colour 20 mm to the right of depth, a wall at 1 m: rs.align shifts it by fx·20/1000 px."""
    intr = Intrinsics(width=64, height=48, fx=100.0, fy=100.0, cx=31.5, cy=23.5)
    depth = np.full((2, 48, 64), 1000, np.uint16)
    depth[1, :, 40:] = 0  # no depth: no colour there
    color = np.zeros((2, 48, 64, 3), np.uint8)
    color[..., 0] = np.arange(64)[None, None, :] * 4  # red = 4 × column
    color[..., 1] = np.arange(48)[None, :, None] * 5  # green = 5 × row
    color[..., 2] = [[[10]], [[20]]]  # blue: the frame
    path = tmp_path / f"colour{_suffix(tmp_path)}"
    write_bag(path, depth, intr, color=color, depth_to_color_mm=(20.0, 0.0, 0.0))
    rec = BagRecording(path)
    assert rec.has_color and rec.depth_unit_mm == 1.0
    for k, frame in enumerate(rec):
        c = frame.color
        assert c.dtype == np.uint8 and c.shape == (48, 64, 3) and frame.flags == ()
        # the colour column each depth pixel took: 2 px to the right (rs.align maps the pixel's
        # corners and rounds, so a column on the boundary may take its neighbour)
        shift = c[5:-5, 5:30, 0].astype(int) // 4 - np.arange(5, 30)
        assert np.median(shift) == 2 and (abs(shift - 2) <= 1).all(), shift
        rows = c[5:-5, 5:30, 1].astype(int) // 5 - np.arange(5, 43)[:, None]
        assert np.median(rows) == 0 and (abs(rows) <= 1).all(), rows
        assert (c[5:-5, 5:30, 2] == 10 * (k + 1)).all()
    assert (rec[1].color[:, 41:] == 0).all()


def test_given_intrinsics_and_depth_unit_override(recorded):
    mine = Intrinsics(width=64, height=48, fx=90.0, fy=90.0, cx=32.0, cy=24.0, depth_unit_mm=0.125)
    rec = BagRecording(recorded, intrinsics=mine)
    assert rec.source_intrinsics == mine and rec.intrinsics_source == "given"
    assert rec.depth_unit_mm == 0.125
    rec = BagRecording(recorded, depth_unit_mm=0.25)
    assert rec.depth_unit_mm == 0.25 and rec[0].depth_mm[1, 0] == 2000
    with pytest.warns(RecordingWarning, match="depth scale says 0.125 mm"):
        rec = BagRecording(recorded, intrinsics=KINECT_V1.scaled(0.1))
    assert rec.depth_unit_mm == 0.125  # the file's scale, not the preset's unit
    wrong = Intrinsics(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5,
                       depth_unit_mm=0.125)  # fmt: skip
    with pytest.raises(RecordingError, match="images are 64x48 but the intrinsics"):
        BagRecording(recorded, intrinsics=wrong)


@pytest.mark.parametrize("kind", ["empty", "random", "text", "truncated", "missing"])
def test_a_bad_file_is_a_one_line_recording_error(recorded, tmp_path, kind):
    path = tmp_path / f"bad{recorded.suffix}"
    good = recorded.read_bytes()
    rng = np.random.default_rng(0)
    data = {"empty": b"", "random": rng.bytes(4000), "text": b"#ROSBAG V2.0\nnot really\n",
            "truncated": good[: len(good) // 2], "missing": None}[kind]  # fmt: skip
    if data is not None:
        path.write_bytes(data)
    with pytest.raises(RecordingError) as e:
        BagRecording(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and "\n" not in msg, msg


def test_an_unreadable_frame_follows_on_error(recorded, monkeypatch):
    decode = BagRecording._decode_depth

    def broken(self, raw, pos):
        if pos == 1:
            raise RecordingError(f"{self.path}: depth frame 1 is garbled")
        return decode(self, raw, pos)

    monkeypatch.setattr(BagRecording, "_decode_depth", broken)
    with pytest.raises(RecordingError, match="garbled"):
        BagRecording(recorded)[1]
    rec = BagRecording(recorded, on_error="skip")
    with pytest.warns(RecordingWarning, match="frame 1 skipped"):
        frames = list(rec)
    assert [f.ok for f in frames] == [True, False, True, True]
    assert frames[1].flags == ("unreadable",) and not frames[1].depth_mm.any()
    assert frames[1].timestamp == pytest.approx(STAMPS[1]) and frames[2].depth_mm[1, 0] == 1020


@pytest.mark.slow
def test_tracked_end_to_end(tmp_path):
    """Two frames of a synthetic recording as a bag (depth in mm, colour aligned to it), tracked
    from the ground truth's first pose like the folder they came from."""
    from jaxhand.io import open_recording
    from jaxhand.synth import make_recording
    from jaxhand.tracker import Tracker, TrackerConfig

    folder = open_recording(make_recording("reach", tmp_path / "reach", first=2))
    depth = np.stack([f.depth_mm.astype(np.uint16) for f in folder])
    color = np.stack([f.color for f in folder])
    path = write_bag(tmp_path / f"reach{_suffix(tmp_path)}", depth, folder.source_intrinsics,
                     color=color, timestamps_s=folder.timestamps)  # fmt: skip
    rec = BagRecording(path)
    assert rec.intrinsics == folder.intrinsics and len(rec) == 2
    first = rec[0]
    np.testing.assert_array_equal(first.depth_mm, folder[0].depth_mm)
    has = first.depth_mm > 0
    same = (first.color == folder[0].color).all(axis=-1)
    assert same[has].mean() > 0.9  # rs.align may take a neighbouring pixel on a rounding tie
    assert not first.color[~has].any()  # no depth, no aligned colour

    gt = folder.groundtruth_keypoints()
    results = {}
    for name, r in (("folder", folder), ("bag", rec)):
        tracker = Tracker(TrackerConfig.with_hypotheses(4, 2, 9, thesis=True))
        state = tracker.state_from_keypoints(gt[0])
        results[name] = list(tracker.track(r, state=state))
    for a, b in zip(results["folder"], results["bag"], strict=True):
        assert b.frame == a.frame and b.time == pytest.approx(a.time)
        err = np.linalg.norm(b.keypoints - gt[b.position], axis=-1).mean()
        assert err < 15.0, err
        np.testing.assert_allclose(b.keypoints, a.keypoints, atol=1.0)


# A ROS 1 .bag of 3 depth frames (16x12, 0.125 mm per count, fx=20.5 fy=21.25 cx=7.75 cy=5.5,
# frame t at 1000 + 10 t + column mm, none at (0, 0); timestamps 0, 33.3, 71.2 ms), written by
# write_bag under pyrealsense2 2.56.5: LZMA-compressed, base85.
FIXTURE = [
    "{Wp48S^xk9=GL@E0stWa8~^|S5YJf5;A7DvX<Yyjl!fJ0$n2hOsLon70=u*HE{RWAX>k%PgwfzN(qA;9j3t6&X~pM){HLFj-",
    "~l}>z%PgmII=qQhIw7h#Q(f0tk(4cP<3#BA%PDD2$>u~FciNTVg1GVjI^1rv6Z|Y=Ypam-RWg_`CAhr930k1mr$L^%VZl5+V",
    "~8Y;#AzdIj7$8I<p2G^TilQdh0(U517_6pND5KsFX$dH<H`9+V3EK@;RiWt^@hQ(*vW`&)g~tUfOfor#)3ohPQsgmb3?rVCj",
    "<6F(g$|&S#E9XjEkO2ZN--^J?i%IZ7M00@h?0afF%6F7n$I^_H9bo`|L2>V^Hdh!$^9#Gh!XWkK&$DRG{X9Gg!Zo*X{Jy2r0",
    "?JKztUV=uB0%y`y8!s)z~P42KFqsG3M=C5cb>dL`zk`pf+rGzCAUMjeBsu0YV7g<zQd#BlbkgGgd^m%4wZrJGZmexwP{h%~I",
    "4I|&)Do@tDimjf0hsp1Pn$9Q`X;q0@#scB~Y@kmSmt@_t?q#>}5gg`TY>U;7lxhEJxyn$FyTD4mfVYDQXJ2p;tG_AFmqakVW",
    "i%tctt-mR?69lM95~3{E&_cfbLho{Xw<LdA|4^(mXvxQXiE9`c}65C`Utaai!uCrt31UjKPH+bt6jZWL@jaHH&gSuplld*SY",
    "^$zBVyEsH5%u>;rYeEJ$%-XzLT}g`jWjT(`D(x1R!2d36gaJ5KM$3T`PnXBaGNQb*+LaL2JVwowB_0`&*6e*IgQJc=mUzH=>",
    ")2kLHz;B|!K6(RIbpwbZGRCQ=#Gr8k=Re1#0qM3IA^gdP<GExb~Es|DbiCTa1Ad46RB`JDmB9K$2}LpN6Fyr^4_ns<d#UBaX",
    "eY;TLl9y&2LDQI*B3pGNjjc$QU2T=#PIQ}cac4`F<JG%<uV=f99wD2FRk(O3rU^2(eHsR}0O)?d8CN0JDSrngNpi})ST34IC",
    ";iP16p=00*5vEXYjWYEGy|LYst0cNMIXhP^Wtphlv9RfwpQ+~j5h(^{Z!9tN>|Dn)rcRXiLbo11PzRI>+qV_^^r(^J_*{P>w",
    "=SG0y4%Ly3_vJVD3iv%0j{Je?`K;H{uh%`ySLUO+!KY_>sD5}bBF$9*)vx5k@#R{FRX785gJh^J|*iLOxsJlNSV(IVj($y<F",
    "_=^s!)%>ci1PAk?N1&&IY0)*~Ysz0KHR6iCI?r1x|sYjV2;#XDx>;wQO8(&eValowfu6Kabrg>JtZetwnhu)bIu3AWY2G1b{",
    "lA?(t%BcO`bkDeWbyvYz;eH>8yV>FQX}hI@u}w?#<mYbeZQxDJ_x9?<;;HTEM&cOLAOUp0TOP-h+LtFOzbl{_t<eyzx(&4Mx",
    "`vdOxQ4-k;`k1ZeQIWa4A6Net`_UqCfsFrh2eXv#z{HDP%@ICh_*Y#V0`>I!iha6ty9T)xJ($cWCnC(VFcvO*~K>^L!K=3kV",
    "i$7TcR=xSMhrkbuo6#noL8VG^!kuF25|TQm`Xpm}ef=A?r%f!Ni`rilMld)gTFI$7*UZt?%~On^1O1IvZ~c^1CP<Jr6y((=a",
    "+H27!1_VtTh=SC&*=#7ArlCM=8yYHYzyDipbQ`Z4P0;;3=e?A5=;9;eYD}PE=#;jUD3~|a2ql*OfIVy$;xozhoC}D+RqQJpi",
    "-nYEn4eJ@vqDa1rU<ys57@SoT^J{Q;01|R5?_|hQbXjNNp?jgRvg6zQMXo-2z<TH^3)zn#^+_%%)CaZYC?+pG2z9007aj<Ds",
    ";#cNWs?aS*vn{8xy6m~WMRmLMe&4=xdwPUnj&i)G!W5&Dv$VbtHD1Ei^0wg0f=P*BEHv2o=>2YRI&zdl?Vt;O9@i=d|sL|0s",
    "+1nm%^{Gf!QGKwDt)NLHGOfVN2N!B6&$)!xts>|=h?hCHPJaE>VtR(8cy$HNA!1Rcv2RK5(lJr$p$oV>r#3$e@f2tb54o_Z^",
    "*;Ty*71RnG6j0hDQI=z!!?q+8?R}aI?)Y4GbxzDYrnTCkH~)*1{nFV@XBEPdOmezTmlwsT9MPGf+4j7vBlfo4MUYA$aSkD#O",
    "jj@-H3ff)2YwRQ``wLj)bS`JOOJgRurYRetS{r51<Y+1YgU1)M9L*$Ml@9|n=J`BpN0mbAPq9mI4A-DRusp;I}IR@1<O)T$V",
    "@D}wanaUC*T5y5bS{o=>b3zTpo{%m=e?lpg;G>O%hsN%k$TT6rV!E_M)-b(KyUzrUY@N<`Z68S`4Uz+ezPp%Hoi~IU@sWuH&",
    "MwLNvQdS05Ejc~#l>%_{J+qS~ia^)^#ufMd%#hmpM0wajb;wn-<unEE@>R)VUrdNhx~ctP}==?0}FALPpd8{KETwh({yatx}",
    "0VHrpcmKSNUU)Y7!?-n2gBcnf(I1F+aKXpn5H8x8tEinA;Ma@Jj;@P~84NBUyseLJrThi53g3Gse06*Af2n&dsD679rLx@p?",
    "poDR{H@Kf2EiKHOB=Wk^rTr}+hSD4X42y~XpZT?jLoVmM<B=5--?0BlhsnKU3iv=C8ABUtD~E=C_o(cF(G9_E71w#Ikq&_Kv",
    "VYw2{YgFnny>6CC!l&$Z2i08mLTQ|7i-)@6&jnv3gqX8D(DpQ)U1V;d9P1KWW>MeK4Z(<kcPeSK^b|;bp9eC4O843@s;J{!m",
    "uoVw|rxp00CZb{ZJR@+*!p-EgPGx))Ju|JVW4j%<_=8+w|Oy1!F%=EnI(VVbRP=)n&T>lONERA`my5Lndlsqib-OE#m>mhm+",
    "0%9X0yC`E{D9f$%qV`-MzGf&%7B2mrrh%G_!BH`8bH+^JzPlJ@o<s_UzUpo8PJFmTFYF{n_;)GJ{yl-oIJoaLSqlau@|?A8?",
    "1c@<7U>rxL4>xiRT9+a!lcp*avjzm}=x4;ZEOJ^<uKBJv|0Zx-k?vFoyUm(dkJV@~Ip!fhoU2b!G#OfkY2#m*~I{GF!kotbi",
    "@iW^vIHG{6>$RgMv+v)1D8IO|nJ2nmsvk#PqQ)b_fs~y%(6{vaX1O7tINwS-OTC_URJ9`1D4vggADe77XC%Vj^Ll|QHP8<)Y",
    "nB5ulxO%v?OdtJY;;#ZmOYKR;$)BOyVO`mKeYiI3nY_TAdtI!NnGe4#2RMx^f2NYccVX8zmU+4Gk1F$d)~$%EJ;WasX`;OH&",
    "eTp=-uR7^TC}NaIwQ^yfWEi?>NP+>|ow+4y78Kl=wRhLas(}ps6+wnzBo_Y{n|~1GN+%Hw^|MxIIUZW#0AlA&<v4f(hmsh^R",
    "idxDVDTm^FsF2}0I7#<L)v^pA5GT#a^_8*w@5yOrk0eMkXvhks{w@6W(k;Tg@uIO-*p!2i)UNx?B-_-s>^5&Q$+u>yzhqLn}",
    "-)v-WXg>ieF0_%~Q<A}4}v&5{Xnm7?pxyQFoF<cd9=99scxySs4$*Fo8N3c(wdqL7{Y;D6?N(YP~>p(nnhNwirKNF@u$QM@D",
    "JTLfggYV*#@f@zrV#BgMN}F}K4C~S&sWXQ=5M?vX?%Sp75GE@+rKbIlO6nGedNJ`=p%XlD-1gyKXgl`d6aYpNuD0uhWv?6Hf",
    "C<?6Y5J6l3pL}ONOyjgST_@kY`HA&N<6<1!T%wTLw(==OIPR{U2d*`OgeQH?vwxw`}?5h&W*e}+u5HVEPS*WDysN21cF6T`_",
    ">Ah-qNgf>)XT)a4iU{F|*EABrIVQ`_&#Xf%zie6ic~qoKd|r*fo~x%YqI;cQwlU^Yc~clHiQWaH3~Y-xxF7`x&)TJrbkv8&X",
    "*!uQrj(=cCM$lK|pQL@h2#A*hD|110W5jz<OtM|jeVt-NfG><EXQ#5gtS3)Boys>M}ob8zqc?i|<i?*GoU-c-v!%>}OGSFhR",
    "KW)hj)lD=*_>~7~w;^)$>TY~(1!mzoyDz9S1I5U<Ai_v(ygra9to5Xw4Yrbj7XEu+-+uqF@)W2HTyuFOGf6C;Qyv!7RChJJH",
    "m9x-`cfv~)uZJ|o5f=?lRi3QHo*#|%63&M3@UEXpNgo_vrx5<8-bs2IIdKW*#8uu889Lz&Tn7NbSyy-nXIy%lCb(3^+g_LUK",
    "|Cs3e%_-DQ%U*)dS-{MD3abax6(=9I~^ccJbXpnDOnNrZp4QNbJjBWRPML!=;a|6OU+h_2K^e$sWgd~@^OTUMMea-+xwa`FN",
    "~38TFZbsPS-Hgnrb4{?$D68z8+D>W-7SG^k5fbqVC34PwlpRdBrj@SiOnZ(J>@91BHdX(B*$}xO$hWPa40j9`jPN=3!sdb@S",
    "O<FKxl1DO8?`Fj5Z~;aAtT^ib&=u+hq>hv4K{OT&3J3`=eGbWQ<V2rZA9a+tPn2=QuptMdb+C_eIr6<XwN4*QawG7igwmU6(",
    "^4iSD+%*9OZLL)30auT(oinzdeAL^jpsMxKQ5H2SUU**`GReB;*%5&s?(h?6oy{+Nh$1z4xE&>Yv{E38!v)$`5G?L<r&wkD$",
    "(Rn6fee+%*Rl}1rG8=@EW^rxz<X`;9r*vvnqSgPBbb0D*Gl9&5c0ao>$I3j6Q2c(cRyumv{@wK&(8YPLlDEs(J|f1gSg87Sq",
    ")GK|oXL6dukOAm4{auC#lGma4%}m@4O%PINV2Jnz6?xW(8|W+%TF8u+OVi-Gng^R7b7D9>oZeg`eiVCa#K>%B}i@5_H`=`(<",
    "VUv97mizqWZ;C=og#l<}sxY-%?+A{XJ3U4n1f9n-|@;yYs$w*AS^hGJv24zcQU1+af|+kiF_W4f0Rj;&toZOT)?PuO0>F1A(",
    "?j8TyC2I|3BexdSEMEbaL}P*vjC&uwMYz*}*VMNWhWpjsyVZtl?aQbeu7ujt1B=;Gw(E?54z;|^7+4gPjtJQSj^T6BHLeKL1",
    "lF!$HG-dPvE7W=6l_f2eXe=!rz+8VqyI0Tx1Hr6cs;gIa8VmV&mdgwg%W6L{oHoPogc2**CHaVBzSe)V^`8koZGkV0l_F!GW",
    "oT)!)V_Ai&%3Op(4ce=%Eo@~dd%^M~5{2e!jSY-ID9I?jY(rHv!=1ki(tVib7+DnfC6j%awuek#zc6ipin<)q{1z{Sf#)tpj",
    "5X)@z3*$(XFr%<!(AYQ+YO#MEWqhdvg%D(`Dc}$;25ZqC{(&25t__6Ml|+yQ+CNRK6-yV+bYf3%c?Tuho*77^8O%uM4t;0c5",
    "AMTP&IbX+nsu>2`#ifw_qvOzB-ahna)ExWB0a^O2)PxIfKA&id1fQDrj6K13hrvQIEokK0s!pD!Gn(EYZu=4T+&vd(7D8al}",
    "vXSw{SYAH~3Z=u=&uxWpUK#_O0;nDaoOmWb`%>GC?iRS(M9$Pg8NdofB$*(O6}7sINy=c;On9pQq-qdv4j`++eMif78Mlr<c",
    ")rg+xGnD*-1+ar8{oP*h5nLSkX-@nSGHkevvk7qfajA8xlPUl3L6XR$=Bd=?$oL;LNZgeUMs!=W*WAt8Ej^!HE)RNn@mdDz1",
    "3F9w=@C6cda8{a@@+Y7{w>K|D3ayvve-jX1{UR~GWpJ<wtEfP^$+C)|>@pESGndiztH5W1H*iDuS?!IZLRhph@v7jK&N#{@R",
    "_g^XWraJ=GN$>$V+L%2=?;O_?~j$4lHS$RN#cr!TC_x2i#DQW$i}ljMSptkm*x!T!|sUz(MXU2rO+xt`64{{Hv~3CVToj;LU",
    "UMn4S9xlmfHyG>w+-ux9*Omv}g%~_ymSWxH{a!2K-zG1-?496D}5R5~B&<y3}j4{pVbpe$8D4h;}o9mrGBoZD8hZ2G)n7>1<",
    "U~V`(OtF^BxO!R+;Bq-3r?;632tC+GwX$o1BQxbr#y-gF!0_4Unpc`G&ZG5=?~b_&|5I+~gSHn18=T#2{_0`q(#d|Caswz(u",
    "sg<NKIk7LbFu0FpJR3yVtD~IOV%rT@vR(x&mc8C-fmaN2kF@3N7G>zsjEhJTZC7|R5J9m^7F0s`AP0S#hCR!EwKwE#51_b6{",
    "M5#j_DS@&)s|^2(S)@j|xA#snHwP#SeMxj{6=fHfdGieVjVC*I!B?7n{q2s{+vEhe+05c-{&1<Ju3%$4XhySf<lK<CZLHCi3",
    "Ei7(PQbESylM#|8+?VMi`WQBZ=Fb>Hiev|-cSFzD|msd+859skyos-iojAy2eGnoN+Q|xo83i_?Jf4hN^*UA3joSFpulM#%2",
    "}7X2VmbJ@Qpl+N5}MVcz|Bz_k?gF1D{aP#Au72jasb1B4Z0A#d)*<-vSI9TdK}g_y0QlB4_<p8d1b56O*4XlUovYT2tpfJHz",
    "5zUxOFNuD4OlVyGv^#mFB_tT!_V9bZBvk$Q>s#m+ixrPqE3GWuR_<ZdtzE(HftQ6d}*fS3RPC0$;RBl<y4+;k4b03!SlBkfG",
    "faz3_9*}>~=lantAj_*!i-L90ihH)A?^KaOCh>vprI3yL?e65_9zjVTT+#EM%4T(8gywrV|SzQg>kI}ew_Kr(#VCwG+P+8?v",
    "T-xoOLNzmChffy?A>bdKShl>2y2Rgs8vyb4KZ1|pyZWC@+PO=}0BHopbr)f_yb`n46k&v|V4vefQDV)Cg7gDvSjOb{=RlM0&",
    "Mgf^)q^U0ww#ApTc6lg2CuYDTUp$?LA?623aBcgsZqXt?vtpKB7jnL=JTeL=C+IOkQB%K^1*XAC9roC^?t?pZK+W_A8q%N<k",
    "*guA72magQb`nA`H5aJLc2-_fJ6t+cQdLm-?;zf>fA%%Ys1J6v#@0m-X-;nk5kIEM}yO{U27c+6o2gdF11X0n6fj?o%KnrtN",
    "rm!CNPe)1f&0K2?qGGe9GQo)xQG?qnNddF((?$lPcqU+FWd0M|L_4+E?2!9*g+BY|DB5V_?+CAW@0v(@Q6t#lY8bVR^rhW#v",
    "uaPLfWt}DlXVBYgtOBN`Jm1&e}mSE#15Ou3G*-48oly(vyqe#AA<c87c*3}ZZYGXCZT0U9DkG8%_BF1FLtbi+enqeZX6OQ!&",
    "S_qz#*l{otiP0g-+q@WQN%MS7NU5E8&F9oAWOyvFOFj|vO}0TAdoZa%cT<xBj^K7`2ttSfKT(YjhP_z#<{xrt4k|oCvP{HUP",
    "ENhZj%2@~7APCp==(;4#+8W_F;%3|-)RsfwIGVX2dj{Pf}$I%857qrz7842FmvxTftt5Ljy_V}R$a9LaUd=KWF2p@&drL4J{",
    "o@tX!hYVnTZDDmAWN{ubUau%nZ701>)t24CB~Mts{(lyx{*o2WcvI-01}jF%NJ^`<LU@_Skj)=x+gUfxJdXFrOQl`?3z1V_o",
    "y+yMFrDKj~I7b7igVouPLc+NLhWjpv}ur3WIoLg-<9c~NUs8-f#k1NJDpQ!DC?elR5FwacUg`a<x<U5r9zv{rGaHJ!N4+DGj",
    "&FWvCQ$;{zH6R4(NVg<6a@%~?A^10teJt+i5UTA+-9PY(8`T0-Zq0Bi;F;%|+I({y%>QqSUSLIC*8SMp5u9V_ds2GCgP_wuL",
    "k2ff!H11=VhO;dR{s0iUC9}5@UNQ8`-<dWK54N$Q4}$bgD){T}cW@m?)LE;vly-}!_6gZAR;O#paCZgs#5AeCwy;YmDUI8Ns",
    "gCODTlZxrtDc(Y5>PdUS)aY)z}_Cp&jBG44m3Got==2)r1aVWNr^O@_8YapN;rO5YfV<)zlP<|s;qL3<Ue&R<#A8LsN4M;b0",
    "FNHGNnPScgt0t8*1GbJK|J*+kI(fBu}{dCVMMZfHn?#5*B+M=yx$X`EOF{Y+g{<#Cr0+8vBXkN&)ZFTYjxa;JQf_$mw|FsXa",
    "d<aRX?#LrX}w!&PaO>5T-6qj9q~2<Vd94JWGTP|@~^ts#6NJs#q_i;zJ`LtTE;{^cp#1RCWK@q;AyPRr~*pn7FG+-n|=v}C1",
    "$DXq|vmY$cN&{A>M=7KImoe$+FjS?=XUvW>Ap(;K#jhpA^%F*yF4L!I>s3SA{e;{vDVte2ek(a@jPmG?^i~KZLOyn*Lu{cZf",
    "c9GM}dR99^T9k%b7gsKYT5%N&9vV2~LR`1^PhurA8XTbyT67J8V|xRG@N+e~Ws_3#jY8+x&+0$6+(F^{dB%d@C@f1R9Kloml",
    "r(e21!URdW7tFGRa;OPPIYU0qq<nKe|F@@PPnT#LMAom{Ury1&zm?fcvgDHXtw6$6*UkrJ_3i191x9hgXIgD@Yvf3VVe=?oS",
    "*v&t025z!e@eusY|wI6J~ySug0KhLhgvPPRH7~iuTGSs{f6<X`LJVwL|Zom8VCT7r?OMrqKi*R*DFw0WkKn$Q*xgVPK+W3pj",
    "V*o^E+5`9rhfm*F8>rQ&L-i-rp^bi8{pu6!!NWpn(2%yA7SluY<13khHO4H4CL23L7T-x8)-W;trAoCvmqKOntSNk`F9|7eT",
    "TnK$Y`>kYxj=ioB43QYz=rrXA1|G!nC?o}dFxM>YP85&xZhRzb7Yty1BKWzn=`=uuM09aFU3ZRhEU3br1<W{S<5i>F12(MR0",
    "hFvT<1!jkkgn~+b0-hK4v%So0>d2sp%GG&Jm8sS%x-S{MPlq=?a3!qKKRYX>|MZSvj+fht%bBeNK}MjhBeys{uK`LQn*5%~0",
    "ZJb8Lm2Mxz&sUHUmexg;Gg5v6Jeht_w7|wm7Ia7U_dO7zigLIiXKD)HG%1!qHu@iy2O-H(|(>LzRcNVTrS^rN*kSMB)^-tnd",
    "xIk2nJ`3(-z1$ZyMe>?)eMkcM5br8f|vYioRZjY5Tp|r}`2k0-EgDj!$rrOt;YNsg3PiS)Yl%87(>s8LBuJ<&efb{Cuu#VwU",
    "twJR97<>*FwuI>>hYR>fKSV)34vK6P~vwk7Lf-yA+inR@SY@z4<mr>m&pBFMky9h0lHEXHwmBv}othN;2)bAr&T`Pe%&?Y^%",
    "QNLr2ua!6|L_m4`O|Hehd19+4Cz5NIa{fs)EQ4p0BfL~-Y)P20%X6q%RA?@zlMlH$bXzRb+g=Eu|ftn5<gCi6=*MOGrtOpb_",
    "oByU<NbzSh9yl(_0anq$4Jq;`8}9od;Db|U{KDCA6bB7kRl9|`vT2x@Ov>%y7_p9{h5Jmrg0|a2(2@=(QU(FqT5)QYsgV@uc",
    "Pj)3$*wN^p9&vf8@E1rO<qZc1Z%0z>&x&N8V%|}7^nTc153)SCx-OPBDQ?~;k)U|L%XtQH}@N~O__69n00-;xM&E}kbYrUws",
    "?wi*t9|NPu+M7vC$|`PBl#Nufi3=0l@WQ5U%_Mdr+j`11n;u++v=t9})l5N8eqbP!LYt9KXxQ@~!!CMz}=LtY@~5Fj8-tkOv",
    "^dJ8^-wM$7*&3`L$R<u`!tZPUnoh8b)ZmCvD%WG_sh0$l^%j74D(w^*hr(Wn+hQ~2m{H5h$x5}@+9VjWixR#mM379+2GzISm",
    "zIt?o(s3@exB5g>(EC%$Rd?<+6#*04`n8bOxqJlgdTjZc(z0_5Z6fkyQ<6M97$`zr75ieAmL3zz~t@{oMWj`g!^a0yb6Mo?h",
    "A^&8dv)g%$RyQBJ<8oyfb&)Pevd~Yi2N_ULLE6tD%+m@*{jx$%m4L_IMT}m6DCknXb`@lVcu#Z|JDSIln~518(^O<ZO;HoQt",
    "@nXK4wH$l0I9r90Cek>qsG11s3N+Kowbmw_nCR|S-Jo@+a9fqB|<%3NlE06fWV!v+L286OXVi;IT*?&DEcUw;RjbHdiw&m!?",
    "3WpST6ESDS3NL)DPi*&+u-jKabPI15K)Xx8{&>QJFiWSp)~Ubn3&>mKTwJ#d!{n5cEGA$VG01)koxsG^>5_F>|b!Tu&K*H||",
    "}bvN~{PY^~H1vYwQ)3**WrLH&w$Dg<}>O|u(Q)VV_N2DGHpL}`Ib?)qGsBy6X{#ue%*c2FCNzWH4d+3=CDq_=a4-6ivU*#K#",
    "mCZ&7H&G{=uxja8)+~-_bCwi@`PUFEiySQ>b5(Gc60v3>`vsB0Vq6Hv8)M_vy>ox=i@`=93+2oial~(Gd1F2xawkcwMpd6QA",
    "&g?ZF@6Wq51`&jLRHp~2@R!zC5<fFTg@R^tyEciS8H16S!P=-l9QvZ8e656Ddo(3ANeyHhW`>@o4kb;q+xs)#0j5&W!k4kUz",
    "{2x>MwHfp#<b{$D-(RecYPQ+;xgfh#b0<>nx}9deR<biLAm!RQ>2R!a}El@O|8w_7+Y-5e;<2PIqAeO?isrp{<>4&K`1zv7j",
    "p}QT{*=8)Gc^`_p)$f6yIW{vEp4JGX|Dp!dqHw0((si28*P8B+O}_{=R~#WV|L312KP8OgyhqU#YD^W+u$Qxkjeydf(FK_9*",
    "ITC(xFI3plPmNvLg$SU51JzsSC;gxH*as!CYeVA7ror!m>xe_qa0_24!=+`uiTOQWcw!g(R4bczkj0o^kVx%KEHY2YYC=3`Y",
    "2;wB%@KyUqAtSkf>ZzMorabgD==_wAbW3sVC8_I@Hd1i4$v>_B>%PW3B0JpCF=(fRw75cbgA9iClfVo@D2)FEiUSeleD~+zJ",
    "ifwHyX49R(K|eeg13~uknetCd@5z8=>Fd$)rVKY<a&GZt3*aPr-HSviPtMncmaHPuwB$sBQO!_UZ-}wi$@XxVf%m#7J-Fs{x",
    "k%-9c>tS~Bg5FWv_#B7QWsbcHZ%$xc)N(um7Ox)zbTB*>I|_46!q2b_7Hpo`WtxFL)Nk@<WUqA)byUTE+~)C_&(<WZWTc?zH",
    "K=p4})fT;EYsZ{Ei*g1Pnq%I7$@L2s5mA1^M-ja(eMwbc8wglTX6w#e>m^<i|woGdv6Q?L2GN@Q;H?;$<Y}5h9Uu-6WOoojT",
    "aP^L(veMa|6B>rg~M34M%h&nn?O$3n(ZI!PWC09e}Ct5YZ(t%CRNl7GxwqRisV@wt0DZoJ9(BjZwQ?IL`ZkzcalfyNvnN$UB",
    "<gBJJj;<QIX<Dlb)vz@T?+K;LKz2njC2WL}8CpLU9M36X$IXdmrR1GRu$5wB}cQtQCg8Jk#sQ8d#I(HI5t`7$o*a-q|*D_Bf",
    ")&35WqQ%FR1@Om3h(VVDw|Ihrh7r0*H0bMKI9|y&a~5)~#uGTsP%l}T9yV?Uf;K>5#uR;+EaMs(10qYNmlOJY6SwB9V~W=^w",
    "4%ZBEM6n2S=|O`|EyJDzV%U>#LPSL3rWa<J10E(EeX&phUjFfE;1OokY3bCOJTw3PCq|;4yY;V&=;)DuN+e$_o}v3SxZSsDg",
    "c-j>lzo*;!7!OVy#tyF=EEM4##YG*W;{~iN{jhuu%<{hY>d@c<vRKV?Kd_rcG(g_8PFrOs_foP73UHl{G!G$H0-oEbA*-JVJ",
    "<#gH<jJEsGI24Au-C|3>MVbeHTwh)DKsE%n*|{QuF|uTemTKKonNL@xC@cQQt;cCT?)987c)`w>k%M2}I5oPgYxXze@<W1Le",
    "nroSwNIaYU$lZBvS&1J>YDGY@yeo0p}Lxgyi0k8wy(@&nwfchhB&4CtW-f#(Tv9)EQ*3_XL(4ay#ffm#-{9GUKFg;lRMj0Vg",
    "-6{Cq&32b?9mwkK62=yZrDaa&;KMjH@S%en;PR>SI(hqI-bSWkBs(c(Tht^@d3C$U$S8l8wPWcPGkl+=JH;QwU36ohScRFjG",
    "DtkAEnAN&4Q=5}H8w@bq-bGuxZ>*2l^HEyDF3~)+~8b&!>uc;5-z4dwvRSEn2k|bmso6Rw+;oNDNGhA+ir%cCE$A<bGA4CKz",
    "g~PyyG&QD=Wxq*Yv_`cD{550O}_)&Mr+C?kgi`9*SyC#D_vs1GK$r0}QY{JC`MSJ~ZUE;ouB*RxO#}bh7KD&{*eKCHzLkn>g",
    "sw>a-VI5x&1YTluCJTpVFGC;U2h_7+49hst4JYHEnk000009?5)Uer4UA00D(Z(#HV+c@<q|vBYQl0ssI200dcD",
]
