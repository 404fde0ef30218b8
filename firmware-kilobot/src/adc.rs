//! The ADC: high-gain (ADC0) and low-gain (ADC1) IR amplitudes, triggered by the analog
//! comparator as kilolib sets it up (clk/8, AREF), and one-shot reads of the battery (ADC6).

use avr_device::atmega328p::ADC;

/// ADC channels the Kilobot wires.
pub mod channel {
    pub const HIGH_GAIN: u8 = 0;
    pub const LOW_GAIN: u8 = 1;
    pub const BATTERY: u8 = 6;
}

fn regs() -> ADC {
    // SAFETY: the ADC serves only the receiver (its interrupts and, with the receiver idle and
    // interrupts off, the battery reading); no two users are active at once.
    unsafe { ADC::steal() }
}

/// Arms a conversion of `ch` on the next comparator edge (kilolib `adc_trigger_*_gain`).
#[inline(always)]
pub fn trigger_on_comparator(ch: u8) {
    let adc = regs();
    // SAFETY: `ch` is one of `channel`'s, reference AREF (REFS = 0).
    adc.admux().write(|w| unsafe { w.bits(ch) });
    adc.adcsra()
        .write(|w| w.aden().set_bit().adate().set_bit().adps().prescaler_8());
    // Trigger source 1: the analog comparator.
    adc.adcsrb().write(|w| w.adts().val_0x01());
}

/// One conversion of `ch` started by software, then the comparator trigger re-armed on the
/// high-gain channel. Call with the receiver idle and interrupts off.
pub fn read_once(ch: u8) -> u16 {
    let adc = regs();
    // SAFETY: `ch` is one of `channel`'s, reference AREF.
    adc.admux().write(|w| unsafe { w.bits(ch) });
    adc.adcsra()
        .write(|w| w.aden().set_bit().adps().prescaler_8().adsc().set_bit());
    while adc.adcsra().read().adsc().bit_is_set() {}
    let value = adc.adc().read().bits();
    trigger_on_comparator(channel::HIGH_GAIN);
    value
}

/// Powers the ADC down (sleep).
pub fn off() {
    let adc = regs();
    adc.adcsra().modify(|_, w| w.aden().clear_bit());
}

/// Powers the ADC up again.
pub fn on() {
    let adc = regs();
    adc.adcsra().modify(|_, w| w.aden().set_bit());
}
