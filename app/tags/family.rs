//! The families' bitmaps, from the code tables of AprilTag's C library: what
//! `apriltag_to_image` draws, one cell a pixel.

use crate::scene::TagFamily;

/// One tag as cells: `total` x `total`, row 0 at the top as the tag is read, `true` white.
/// The black square whose edge is the tag's size is `border` cells wide, centred.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TagBitmap {
    pub total: usize,
    pub border: usize,
    pub cells: Vec<bool>,
}

impl TagBitmap {
    /// The bitmap of `id` in `family`; `None` for an id the family does not have.
    pub fn new(family: TagFamily, id: u32) -> Option<Self> {
        if id >= family.count() {
            return None;
        }
        // SAFETY: the family's create function returns a static table (codes, bit positions)
        // with `ncodes` codes and `nbits` positions, freed by its destroy function below.
        unsafe {
            let ptr = create(family);
            let f = &*ptr;
            let bitmap = (id < f.ncodes).then(|| {
                let code = *f.codes.add(id as usize);
                let n = f.nbits as usize;
                let bit_x = std::slice::from_raw_parts(f.bit_x, n);
                let bit_y = std::slice::from_raw_parts(f.bit_y, n);
                draw(
                    code,
                    bit_x,
                    bit_y,
                    f.width_at_border,
                    f.total_width,
                    f.reversed_border,
                )
            });
            destroy(family, ptr);
            bitmap
        }
    }

    /// Whether the cell at `row`, `col` is white.
    pub fn white(&self, row: usize, col: usize) -> bool {
        self.cells[row * self.total + col]
    }

    /// The bitmap as an 8-bit grey image, `pixels_per_cell` pixels a cell, with a white
    /// margin of `margin_cells` cells around it (for printing).
    pub fn to_image(&self, pixels_per_cell: u32, margin_cells: u32) -> image::GrayImage {
        let cells = self.total as u32 + 2 * margin_cells;
        image::GrayImage::from_fn(cells * pixels_per_cell, cells * pixels_per_cell, |x, y| {
            let (c, r) = (x / pixels_per_cell, y / pixels_per_cell);
            let inside = margin_cells..margin_cells + self.total as u32;
            let white = !(inside.contains(&c) && inside.contains(&r))
                || self.white((r - margin_cells) as usize, (c - margin_cells) as usize);
            image::Luma([if white { 255 } else { 0 }])
        })
    }
}

/// `apriltag_to_image` of AprilTag 3 (apriltag.c), into cells.
fn draw(
    code: u64,
    bit_x: &[u32],
    bit_y: &[u32],
    width_at_border: i32,
    total: i32,
    reversed: bool,
) -> TagBitmap {
    let t = total as usize;
    let mut cells = vec![false; t * t];
    let white_width = width_at_border + if reversed { 0 } else { 2 };
    let start = (total - white_width) / 2;
    let mut set = |row: i32, col: i32| {
        if (0..total).contains(&row) && (0..total).contains(&col) {
            cells[row as usize * t + col as usize] = true;
        }
    };
    for i in 0..white_width - 1 {
        set(start, start + i);
        set(start + i, total - 1 - start);
        set(total - start - 1, start + i + 1);
        set(start + 1 + i, start);
    }
    let border_start = (total - width_at_border) / 2;
    let nbits = bit_x.len();
    for i in 0..nbits {
        if code & (1u64 << (nbits - i - 1)) != 0 {
            // The positions are unsigned in the C struct but may wrap below zero (the data
            // ring outside the border of tagStandard41h12).
            set(
                bit_y[i] as i32 + border_start,
                bit_x[i] as i32 + border_start,
            );
        }
    }
    TagBitmap {
        total: t,
        border: width_at_border as usize,
        cells,
    }
}

pub(crate) fn create(family: TagFamily) -> *mut apriltag_sys::apriltag_family_t {
    // SAFETY: plain constructors of static tables.
    unsafe {
        match family {
            TagFamily::Tag36h11 => apriltag_sys::tag36h11_create(),
            TagFamily::TagStandard41h12 => apriltag_sys::tagStandard41h12_create(),
        }
    }
}

/// # Safety
/// `ptr` must come from [`create`] with the same family, and not be used again.
pub(crate) unsafe fn destroy(family: TagFamily, ptr: *mut apriltag_sys::apriltag_family_t) {
    unsafe {
        match family {
            TagFamily::Tag36h11 => apriltag_sys::tag36h11_destroy(ptr),
            TagFamily::TagStandard41h12 => apriltag_sys::tagStandard41h12_destroy(ptr),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bitmaps_have_the_families_borders() {
        // tag36h11: a white ring, then a black ring, around 6x6 data cells.
        let b = TagBitmap::new(TagFamily::Tag36h11, 0).unwrap();
        assert_eq!((b.total, b.border), (10, 8));
        for k in 0..10 {
            assert!(b.white(0, k) && b.white(9, k) && b.white(k, 0) && b.white(k, 9));
        }
        for k in 1..9 {
            assert!(!b.white(1, k) && !b.white(8, k) && !b.white(k, 1) && !b.white(k, 8));
        }
        // tagStandard41h12: the border is reversed (a white ring inside a black one), data
        // inside and outside it.
        let s = TagBitmap::new(TagFamily::TagStandard41h12, 5).unwrap();
        assert_eq!((s.total, s.border), (9, 5));
        for k in 2..7 {
            assert!(s.white(2, k) && s.white(6, k) && s.white(k, 2) && s.white(k, 6));
        }
        for k in 1..8 {
            assert!(!s.white(1, k) && !s.white(7, k));
        }
        // Ids differ, and the last id is there, one past it is not.
        assert_ne!(b, TagBitmap::new(TagFamily::Tag36h11, 1).unwrap());
        assert!(TagBitmap::new(TagFamily::Tag36h11, 586).is_some());
        assert!(TagBitmap::new(TagFamily::Tag36h11, 587).is_none());
        assert!(TagBitmap::new(TagFamily::TagStandard41h12, 2114).is_some());
    }
}
