//! The picture size a stream declares in its parameter headers: H.264
//! sequence parameter sets (SPS, NAL unit type 7; ITU-T H.264 section
//! 7.3.2.1.1) and MPEG-4 part 2 video object layer headers (VOL, start
//! codes 00 00 01 20-2F; ISO/IEC 14496-2 section 6.2.3).
//!
//! OpenCV returns every frame of a video at the size of its first frame: a
//! stream whose size changes (streams joined with `-c copy`) comes back
//! cropped, without a word. The video source therefore reads the stream's
//! packets a second time, raw (no decoding), and watches their SPS: a new
//! size applies from the packet that carries it (an SPS change starts at an
//! IDR picture, which every earlier picture is displayed before).
//!
//! Packets are Annex B (start codes) or, in MP4/MKV, length-prefixed
//! (4-byte big-endian lengths); both are scanned.

/// Reads bits of an RBSP (emulation-prevention bytes already removed).
struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Bits<'_> {
    fn bit(&mut self) -> Option<u32> {
        let byte = *self.data.get(self.pos / 8)?;
        let b = (byte >> (7 - self.pos % 8)) & 1;
        self.pos += 1;
        Some(b as u32)
    }

    fn bits(&mut self, n: u32) -> Option<u32> {
        let mut v = 0;
        for _ in 0..n {
            v = (v << 1) | self.bit()?;
        }
        Some(v)
    }

    /// Unsigned Exp-Golomb, ue(v); at most 31 leading zeros.
    fn ue(&mut self) -> Option<u32> {
        let mut zeros = 0;
        while self.bit()? == 0 {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        let rest = self.bits(zeros)?;
        Some(((1u64 << zeros) - 1 + rest as u64).min(u32::MAX as u64) as u32)
    }

    /// Signed Exp-Golomb, se(v).
    fn se(&mut self) -> Option<i64> {
        let k = self.ue()? as i64;
        Some(if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) })
    }
}

/// A NAL unit's payload without its emulation-prevention bytes
/// (00 00 03 -> 00 00).
fn rbsp(nal: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(nal.len());
    let mut zeros = 0;
    for &b in nal {
        if zeros >= 2 && b == 3 {
            zeros = 0;
            continue;
        }
        zeros = if b == 0 { zeros + 1 } else { 0 };
        out.push(b);
    }
    out
}

fn skip_scaling_list(r: &mut Bits, size: usize) -> Option<()> {
    let (mut last, mut next) = (8i64, 8i64);
    for _ in 0..size {
        if next != 0 {
            let delta = r.se()?;
            next = (last + delta).rem_euclid(256);
        }
        if next != 0 {
            last = next;
        }
    }
    Some(())
}

/// The displayed picture size (after cropping) of an SPS NAL unit (its
/// header byte first), or `None` if it is not one or is malformed.
pub fn sps_size(nal: &[u8]) -> Option<(u32, u32)> {
    // forbidden_zero_bit 0, nal_ref_idc non-zero (required of an SPS), type 7
    let header = *nal.first()?;
    if header & 0x80 != 0 || header & 0x60 == 0 || header & 0x1f != 7 {
        return None;
    }
    let data = rbsp(&nal[1..]);
    let mut r = Bits {
        data: &data,
        pos: 0,
    };
    let profile_idc = r.bits(8)?;
    if !matches!(
        profile_idc,
        66 | 77 | 88 | 100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135
    ) {
        return None;
    }
    r.bits(16)?; // constraint flags, level_idc
    r.ue()?; // seq_parameter_set_id
    let mut chroma_format_idc = 1;
    let mut separate_colour_plane = 0;
    if matches!(
        profile_idc,
        100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135
    ) {
        chroma_format_idc = r.ue()?;
        if chroma_format_idc > 3 {
            return None;
        }
        if chroma_format_idc == 3 {
            separate_colour_plane = r.bit()?;
        }
        r.ue()?; // bit_depth_luma_minus8
        r.ue()?; // bit_depth_chroma_minus8
        r.bit()?; // qpprime_y_zero_transform_bypass_flag
        if r.bit()? == 1 {
            let lists = if chroma_format_idc == 3 { 12 } else { 8 };
            for i in 0..lists {
                if r.bit()? == 1 {
                    skip_scaling_list(&mut r, if i < 6 { 16 } else { 64 })?;
                }
            }
        }
    }
    r.ue()?; // log2_max_frame_num_minus4
    match r.ue()? {
        0 => {
            r.ue()?; // log2_max_pic_order_cnt_lsb_minus4
        }
        1 => {
            r.bit()?;
            r.se()?;
            r.se()?;
            let n = r.ue()?;
            if n > 255 {
                return None;
            }
            for _ in 0..n {
                r.se()?;
            }
        }
        2 => {}
        _ => return None,
    }
    r.ue()?; // max_num_ref_frames
    r.bit()?; // gaps_in_frame_num_value_allowed_flag
    let w_mbs = r.ue()? as u64 + 1;
    let h_map = r.ue()? as u64 + 1;
    let frame_mbs_only = r.bit()? as u64;
    if frame_mbs_only == 0 {
        r.bit()?; // mb_adaptive_frame_field_flag
    }
    r.bit()?; // direct_8x8_inference_flag
    let (mut cl, mut cr, mut ct, mut cb) = (0u64, 0u64, 0u64, 0u64);
    if r.bit()? == 1 {
        cl = r.ue()? as u64;
        cr = r.ue()? as u64;
        ct = r.ue()? as u64;
        cb = r.ue()? as u64;
    }
    let chroma_array_type = if separate_colour_plane == 1 {
        0
    } else {
        chroma_format_idc
    };
    let (sub_w, sub_h) = match chroma_array_type {
        1 => (2, 2),
        2 => (2, 1),
        _ => (1, 1),
    };
    let (crop_x, crop_y) = if chroma_array_type == 0 {
        (1, 2 - frame_mbs_only)
    } else {
        (sub_w, sub_h * (2 - frame_mbs_only))
    };
    let w = (w_mbs * 16).checked_sub(crop_x * (cl + cr))?;
    let h = ((2 - frame_mbs_only) * h_map * 16).checked_sub(crop_y * (ct + cb))?;
    if w == 0 || h == 0 || w > u32::MAX as u64 || h > u32::MAX as u64 {
        return None;
    }
    Some((w as u32, h as u32))
}

/// NAL units of a packet: Annex B (00 00 01 start codes) if it starts with
/// one, else 4-byte big-endian length prefixes.
fn nal_units(packet: &[u8]) -> Vec<&[u8]> {
    let annex_b = packet.starts_with(&[0, 0, 1]) || packet.starts_with(&[0, 0, 0, 1]);
    let mut out = Vec::new();
    if annex_b {
        let mut starts = Vec::new();
        let mut i = 0;
        while i + 3 <= packet.len() {
            if packet[i] == 0 && packet[i + 1] == 0 && packet[i + 2] == 1 {
                starts.push(i + 3);
                i += 3;
            } else {
                i += 1;
            }
        }
        for (k, &s) in starts.iter().enumerate() {
            let mut e = starts.get(k + 1).map_or(packet.len(), |&n| n - 3);
            // a 4-byte start code leaves a zero at the end of the previous unit
            while e > s && packet[e - 1] == 0 {
                e -= 1;
            }
            out.push(&packet[s..e]);
        }
    } else {
        let mut i = 0;
        while i + 4 <= packet.len() {
            let n = u32::from_be_bytes([packet[i], packet[i + 1], packet[i + 2], packet[i + 3]])
                as usize;
            let Some(end) = (i + 4).checked_add(n).filter(|&e| e <= packet.len()) else {
                break;
            };
            out.push(&packet[i + 4..end]);
            i = end;
        }
    }
    out
}

/// The picture size declared by an SPS in this packet, if it carries one.
pub fn packet_sps_size(packet: &[u8]) -> Option<(u32, u32)> {
    nal_units(packet).into_iter().find_map(sps_size)
}

/// The picture size of an MPEG-4 part 2 VOL header (the bytes after its
/// 00 00 01 2x start code), if it is a rectangular one.
pub fn vol_size(vol: &[u8]) -> Option<(u32, u32)> {
    let mut r = Bits { data: vol, pos: 0 };
    r.bit()?; // random_accessible_vol
    r.bits(8)?; // video_object_type_indication
    let mut verid = 1;
    if r.bit()? == 1 {
        verid = r.bits(4)?;
        r.bits(3)?; // video_object_layer_priority
    }
    if r.bits(4)? == 0xf {
        r.bits(16)?; // par_width, par_height
    }
    if r.bit()? == 1 {
        // vol_control_parameters
        r.bits(3)?; // chroma_format, low_delay
        if r.bit()? == 1 {
            // vbv_parameters: 15+1+15+1+15+1+3+11+1+15+1 bits
            r.bits(79)?;
        }
    }
    let shape = r.bits(2)?;
    if shape == 3 && verid != 1 {
        r.bits(4)?; // video_object_layer_shape_extension
    }
    if r.bit()? != 1 {
        return None; // marker
    }
    let resolution = r.bits(16)?;
    if resolution == 0 || r.bit()? != 1 {
        return None;
    }
    if r.bit()? == 1 {
        // fixed_vop_time_increment: enough bits for resolution - 1
        let bits = (32 - (resolution - 1).leading_zeros()).max(1);
        r.bits(bits)?;
    }
    if shape != 0 {
        return None;
    }
    if r.bit()? != 1 {
        return None;
    }
    let w = r.bits(13)?;
    if r.bit()? != 1 {
        return None;
    }
    let h = r.bits(13)?;
    if r.bit()? != 1 || w == 0 || h == 0 {
        return None;
    }
    Some((w, h))
}

/// The picture size declared by an MPEG-4 part 2 VOL header in this
/// packet, if it carries one.
pub fn packet_vol_size(packet: &[u8]) -> Option<(u32, u32)> {
    let mut i = 0;
    while i + 4 <= packet.len() {
        if packet[i] == 0
            && packet[i + 1] == 0
            && packet[i + 2] == 1
            && packet[i + 3] & 0xf0 == 0x20
        {
            if let Some(s) = vol_size(&packet[i + 4..]) {
                return Some(s);
            }
        }
        i += 1;
    }
    None
}

/// The picture size this packet's parameter headers declare (H.264 SPS
/// or MPEG-4 part 2 VOL), if it carries any.
pub fn packet_picture_size(packet: &[u8]) -> Option<(u32, u32)> {
    packet_sps_size(packet).or_else(|| packet_vol_size(packet))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Write bits MSB first (the test's own SPS encoder).
    struct W {
        bits: Vec<u8>,
    }

    impl W {
        fn u(&mut self, v: u32, n: u32) -> &mut Self {
            for i in (0..n).rev() {
                self.bits.push(((v >> i) & 1) as u8);
            }
            self
        }
        fn ue(&mut self, v: u32) -> &mut Self {
            let x = v as u64 + 1;
            let n = 64 - x.leading_zeros();
            for _ in 1..n {
                self.bits.push(0);
            }
            for i in (0..n).rev() {
                self.bits.push(((x >> i) & 1) as u8);
            }
            self
        }
        fn bytes(&self) -> Vec<u8> {
            let mut b: Vec<u8> = self
                .bits
                .chunks(8)
                .map(|c| {
                    c.iter()
                        .enumerate()
                        .fold(0u8, |a, (i, &x)| a | (x << (7 - i)))
                })
                .collect();
            // rbsp_stop_one_bit already counted by the caller; pad
            if b.is_empty() {
                b.push(0);
            }
            b
        }
    }

    /// A baseline or high-profile SPS for a width x height picture (crop to
    /// the exact size, 4:2:0, progressive).
    fn sps(profile: u32, w: u32, h: u32) -> Vec<u8> {
        let mut wr = W { bits: Vec::new() };
        wr.u(profile, 8).u(0, 8).u(30, 8).ue(0);
        if profile == 100 {
            wr.ue(1).ue(0).ue(0).u(0, 1).u(0, 1);
        }
        let (wm, hm) = (w.div_ceil(16), h.div_ceil(16));
        wr.ue(0)
            .ue(0)
            .ue(2)
            .ue(1)
            .u(0, 1)
            .ue(wm - 1)
            .ue(hm - 1)
            .u(1, 1)
            .u(1, 1);
        let (cr, cb) = ((wm * 16 - w) / 2, (hm * 16 - h) / 2);
        if cr > 0 || cb > 0 {
            wr.u(1, 1).ue(0).ue(cr).ue(0).ue(cb);
        } else {
            wr.u(0, 1);
        }
        wr.u(0, 1).u(1, 1); // vui_parameters_present_flag = 0, stop bit
        let mut nal = vec![0x67];
        nal.extend(wr.bytes());
        nal
    }

    #[test]
    fn sizes_from_baseline_and_high_profile_sps() {
        for (p, w, h) in [
            (66, 1920, 1080),
            (100, 1920, 1080),
            (100, 64, 48),
            (66, 100, 30),
        ] {
            assert_eq!(sps_size(&sps(p, w, h)), Some((w, h)), "profile {p} {w}x{h}");
        }
        // not an SPS, empty, truncated
        assert_eq!(sps_size(&[0x65, 0x88]), None);
        assert_eq!(sps_size(&[]), None);
        assert_eq!(sps_size(&sps(100, 1920, 1080)[..4]), None);
    }

    #[test]
    fn annex_b_and_length_prefixed_packets() {
        let s = sps(100, 160, 96);
        let mut annex = vec![0, 0, 0, 1, 0x09, 0x10, 0, 0, 1];
        annex.extend(&s);
        annex.extend([0, 0, 1, 0x68, 0xee, 0x3c, 0x80]);
        assert_eq!(packet_sps_size(&annex), Some((160, 96)));
        let mut avcc = Vec::new();
        for nal in [&[0x09u8, 0x10][..], &s[..]] {
            avcc.extend((nal.len() as u32).to_be_bytes());
            avcc.extend(nal);
        }
        assert_eq!(packet_sps_size(&avcc), Some((160, 96)));
        // a slice-only packet declares nothing
        assert_eq!(packet_sps_size(&[0, 0, 1, 0x41, 0x9a, 0x02]), None);
    }

    /// A rectangular VOL header as ffmpeg's mpeg4 encoder writes it (with
    /// vol_control_parameters and a fixed VOP rate), built bit by bit.
    fn vol(w: u32, h: u32) -> Vec<u8> {
        let mut wr = W { bits: Vec::new() };
        wr.u(0, 1).u(1, 8).u(1, 1).u(2, 4).u(1, 3); // object layer id, verid 2
        wr.u(1, 4); // aspect ratio 1:1
        wr.u(1, 1).u(1, 2).u(0, 1).u(0, 1); // control params, no vbv
        wr.u(0, 2).u(1, 1).u(25, 16).u(1, 1); // rectangular, 25 ticks/s
        wr.u(1, 1).u(1, 5); // fixed rate: 5 bits for 0..24
        wr.u(1, 1).u(w, 13).u(1, 1).u(h, 13).u(1, 1);
        wr.u(0, 8);
        let mut p = vec![0, 0, 1, 0xb0, 1, 0, 0, 1, 0x20];
        p.extend(wr.bytes());
        p
    }

    #[test]
    fn sizes_from_mpeg4_vol_headers() {
        assert_eq!(packet_picture_size(&vol(96, 48)), Some((96, 48)));
        assert_eq!(packet_picture_size(&vol(1920, 1080)), Some((1920, 1080)));
        // a VOP alone declares nothing; a VOL cut short neither
        assert_eq!(packet_picture_size(&[0, 0, 1, 0xb6, 0x51, 0xe0]), None);
        let v = vol(96, 48);
        assert_eq!(packet_picture_size(&v[..v.len() - 6]), None);
    }

    #[test]
    fn emulation_prevention_bytes_are_removed() {
        assert_eq!(
            rbsp(&[1, 0, 0, 3, 1, 0, 0, 3, 0, 3]),
            vec![1, 0, 0, 1, 0, 0, 0, 3]
        );
    }

    proptest::proptest! {
        /// Any bytes: a size or nothing, never a panic.
        #[test]
        fn arbitrary_packets_never_panic(data in proptest::collection::vec(proptest::num::u8::ANY, 0..200)) {
            let _ = packet_picture_size(&data);
            let _ = vol_size(&data);
            let mut nal = vec![0x67];
            nal.extend(&data);
            let _ = sps_size(&nal);
        }
    }
}
