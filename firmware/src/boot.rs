//! This boot's identifier, from what a board has: a seed its launcher leaves in RAM, or a
//! hardware random number generator.
//!
//! The identifier is what a signed session attests ([`crate::link::Link::set_boot`]): a
//! session recorded on one boot is refused on any other, so identifiers must not repeat.
//! A board that cannot vouch for one gets none ([`crate::link::Link::set_no_boot_id`]) and,
//! provisioned with a key, refuses every signed command rather than run with a guessable
//! identifier.
//!
//! - A **seed** (QEMU's `mps2-an386`: a random word the launcher writes before reset) is
//!   the same at every warm reset of one emulator run, since QEMU's loader writes it again
//!   at each system reset. So the board also counts its warm resets in RAM it never zeroes
//!   ([`next_reset_count`]), and the identifier is a hash of both ([`from_seed`]). A seed of
//!   0 is no seed: the RAM of an emulator started without one.
//! - A **TRNG** (the NUCLEO-F429ZI's) gives a fresh word at every boot; [`from_trng`] runs
//!   the checks its reference manual asks for (RM0090, 24.3.1): the first word after
//!   enabling it is only compared with the next, consecutive words must differ, and a word
//!   read while an error flag is up is not used.
use sha2::{Digest, Sha256};

/// Marks the reset counter's words as written by this firmware (and not RAM's power-on
/// contents).
pub const RESET_MAGIC: u32 = 0x5b00_7c17;

/// The reset counter's words as a board keeps them: [`RESET_MAGIC`], the count, and its
/// complement.
pub type ResetWords = [u32; 3];

/// This boot's count of warm resets and the words to keep for the next one, from the words
/// the board kept (anything at power-on: a count that does not check starts again at 0).
pub fn next_reset_count(kept: ResetWords) -> (u32, ResetWords) {
    let [magic, count, check] = kept;
    let this = if magic == RESET_MAGIC && check == !count {
        count.wrapping_add(1)
    } else {
        0
    };
    (this, [RESET_MAGIC, this, !this])
}

/// The identifier of a boot from its launcher's `seed` and the board's count of warm
/// `resets` since: the first four bytes, little-endian, of SHA-256 of `skyroad-boot`, the
/// seed and the count (each u32 little-endian). `None` for the seed 0 (none was given).
pub fn from_seed(seed: u32, resets: u32) -> Option<u32> {
    if seed == 0 {
        return None;
    }
    let d = Sha256::new()
        .chain_update(b"skyroad-boot")
        .chain_update(seed.to_le_bytes())
        .chain_update(resets.to_le_bytes())
        .finalize();
    let mut id = [0u8; 4];
    id.copy_from_slice(d.get(..4).unwrap_or(&[0; 4]));
    Some(u32::from_le_bytes(id))
}

/// Times [`from_trng`] restarts a failing generator before it gives up.
pub const TRNG_ATTEMPTS: u32 = 4;

/// The identifier from a hardware random number generator: `read` gives its next word, or
/// `None` when the word is not to be used (an error flag up, before or after the read, or
/// no word within the board's bound); `restart` clears the error and restarts the
/// generator. The first word of each attempt is only compared with the second, which must
/// differ from it; after [`TRNG_ATTEMPTS`] failed attempts there is no identifier.
pub fn from_trng(mut read: impl FnMut() -> Option<u32>, mut restart: impl FnMut()) -> Option<u32> {
    for _ in 0..TRNG_ATTEMPTS {
        if let (Some(first), Some(word)) = (read(), read()) {
            if word != first {
                return Some(word);
            }
        }
        restart();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reset_count_starts_at_zero_on_power_on_garbage_and_counts_warm_resets() {
        let (c0, kept) = next_reset_count([0, 0, 0]);
        assert_eq!(c0, 0);
        let (c1, kept) = next_reset_count(kept);
        let (c2, _) = next_reset_count(kept);
        assert_eq!((c1, c2), (1, 2));
        // A flipped bit in the count, or another magic, is RAM's noise, not a count.
        assert_eq!(next_reset_count([RESET_MAGIC, 7, !6]).0, 0);
        assert_eq!(next_reset_count([RESET_MAGIC ^ 1, 7, !7]).0, 0);
        assert_eq!(next_reset_count([RESET_MAGIC, 7, !7]).0, 8);
    }

    #[test]
    fn a_seed_gives_a_new_identifier_at_every_warm_reset_and_no_seed_none() {
        assert_eq!(from_seed(0, 0), None);
        assert_eq!(from_seed(0, 5), None);
        let ids: std::collections::BTreeSet<u32> = (0..1000)
            .filter_map(|r| from_seed(0x1234_5679, r))
            .collect();
        assert_eq!(ids.len(), 1000, "no identifier repeats over warm resets");
        assert_ne!(from_seed(0x1234_5679, 0), from_seed(0x1234_567b, 0));
        // The documented construction, for a client that checks it.
        let d = Sha256::digest(
            [
                &b"skyroad-boot"[..],
                &3u32.to_le_bytes(),
                &1u32.to_le_bytes(),
            ]
            .concat(),
        );
        assert_eq!(
            from_seed(3, 1),
            Some(u32::from_le_bytes([d[0], d[1], d[2], d[3]]))
        );
    }

    #[test]
    fn a_trng_word_is_used_only_when_it_differs_from_the_one_before_and_no_flag_was_up() {
        let mut words = [7u32, 9].into_iter();
        assert_eq!(from_trng(|| words.next(), || {}), Some(9));
        // A stuck generator (the same word again and again) never gives an identifier.
        let mut restarts = 0;
        assert_eq!(from_trng(|| Some(5), || restarts += 1), None);
        assert_eq!(restarts, TRNG_ATTEMPTS);
        // A seed error on the first attempt: restarted, and the next attempt's words used.
        let mut seq = [None, Some(1), Some(2), Some(3)].into_iter();
        let mut restarted = false;
        assert_eq!(
            from_trng(|| seq.next().flatten(), || restarted = true),
            Some(3)
        );
        assert!(restarted);
        // Flags up at every read.
        assert_eq!(from_trng(|| None, || {}), None);
    }
}
