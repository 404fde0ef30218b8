//! The ADC: high-gain (ADC0) and low-gain (ADC1) IR amplitudes, triggered by the analog
//! comparator as kilolib sets it up (clk/8, AREF), and one-shot reads of the battery (ADC6).

use avr_device::atmega328p::ADC;

const ADEN: u8 = 1 << 7;
const ADSC: u8 = 1 << 6;
const ADATE: u8 = 1 << 5;
const ADIF: u8 = 1 << 4;
const ADPS_8: u8 = 0b011;
const ADTS_COMPARATOR: u8 = 0b001;

/// ADC channels the Kilobot wires.
pub mod channel {
    pub const HIGH_GAIN: u8 = 0;
    pub const LOW_GAIN: u8 = 1;
    pub const BATTERY: u8 = 6;
}

fn regs() -> ADC {
    // SAFETY: the ADC registers are used only through this module (main loop and the receive interrupt, which never run at once); `steal` only names them.
    unsafe { avr_device::atmega328p::Peripherals::steal() }.ADC
}

/// Arms a conversion of `ch` on the next comparator edge (kilolib `adc_trigger_*_gain`).
pub fn trigger_on_comparator(ch: u8) {
    let adc = regs();
    // SAFETY: a raw ADMUX value made of its datasheet bit fields; the register accepts every such value.
    adc.admux().write(|w| unsafe { w.bits(ch) });
    // SAFETY: a raw ADCSRA value made of its datasheet bit fields; the register accepts every such value.
    adc.adcsra().write(|w| unsafe { w.bits(ADEN | ADATE | ADPS_8) });
    // SAFETY: a raw ADCSRB value made of its datasheet bit fields; the register accepts every such value.
    adc.adcsrb().write(|w| unsafe { w.bits(ADTS_COMPARATOR) });
}

/// The amplitude the comparator edge triggered, waited for as kilolib does.
///
/// If no conversion was triggered (none running nor finished since the last read), one is
/// started here and `None` returned: the caller collects it with [`finish`] at its next
/// interrupt instead of waiting (a wait here would make the interrupt miss the next pulse).
/// On a Kilobot the edge has always started the conversion; simavr does not model the
/// comparator trigger (see the README), so this is the path the simulator takes.
pub fn read_triggered() -> Option<u16> {
    let adc = regs();
    let status = adc.adcsra().read().bits();
    if status & (ADSC | ADIF) == 0 {
        // SAFETY: a raw ADCSRA value made of its datasheet bit fields; the register accepts every such value.
        adc.adcsra().write(|w| unsafe { w.bits(status | ADSC) });
        return None;
    }
    Some(finish())
}

/// Waits for the conversion in progress and returns it, clearing ADIF (write one) so the next
/// read can tell whether a trigger came.
pub fn finish() -> u16 {
    let adc = regs();
    while adc.adcsra().read().bits() & ADSC != 0 {}
    let value = adc.adc().read().bits();
    let status = adc.adcsra().read().bits();
    // SAFETY: a raw ADCSRA value made of its datasheet bit fields; the register accepts every such value.
    adc.adcsra().write(|w| unsafe { w.bits(status | ADIF) });
    value
}

/// One conversion of `ch` started by software, then the comparator trigger re-armed on the
/// high-gain channel. Call with the receiver idle and interrupts off.
pub fn read_once(ch: u8) -> u16 {
    let adc = regs();
    // SAFETY: a raw ADMUX value made of its datasheet bit fields; the register accepts every such value.
    adc.admux().write(|w| unsafe { w.bits(ch) });
    // SAFETY: a raw ADCSRA value made of its datasheet bit fields; the register accepts every such value.
    adc.adcsra().write(|w| unsafe { w.bits(ADEN | ADPS_8 | ADSC) });
    while adc.adcsra().read().bits() & ADSC != 0 {}
    let value = adc.adc().read().bits();
    trigger_on_comparator(channel::HIGH_GAIN);
    value
}

/// Powers the ADC down (sleep).
pub fn off() {
    let adc = regs();
    // SAFETY: a raw ADCSRA value made of its datasheet bit fields; the register accepts every such value.
    adc.adcsra().modify(|r, w| unsafe { w.bits(r.bits() & !ADEN) });
}

/// Powers the ADC up again.
pub fn on() {
    let adc = regs();
    // SAFETY: a raw ADCSRA value made of its datasheet bit fields; the register accepts every such value.
    adc.adcsra().modify(|r, w| unsafe { w.bits(r.bits() | ADEN) });
}
