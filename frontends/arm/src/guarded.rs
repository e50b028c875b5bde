//! [`Guarded`]: any [`Arm`] behind the safety [`Envelope`].

use crate::envelope::{Envelope, EnvelopeError, EnvelopeLimits, Refusal};
use crate::{Arm, ArmState, Command, Fault};

/// Errors of a [`Guarded`] arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GuardedError<E: core::error::Error + 'static> {
    /// The envelope refused the command; the arm was sent a stop instead.
    #[error(transparent)]
    Refused(#[from] Refusal),
    /// The arm reports a fault; it was sent a stop instead.
    #[error("arm faulted: {0}")]
    Faulted(Fault),
    /// The arm itself failed.
    #[error(transparent)]
    Arm(E),
}

/// An arm whose every command passes through a safety [`Envelope`] first: inside commands
/// unchanged, others replaced by the closest command inside, refused ones (and any command while
/// the arm reports a fault) replaced by a stop.
#[derive(Debug)]
pub struct Guarded<A> {
    arm: A,
    envelope: Envelope,
}

impl<A: Arm> Guarded<A>
where
    A::Error: 'static,
{
    /// Puts `arm` behind an envelope with these limits.
    ///
    /// # Errors
    /// Invalid limits.
    pub fn new(arm: A, limits: EnvelopeLimits) -> Result<Self, EnvelopeError> {
        Ok(Self {
            arm,
            envelope: Envelope::new(limits)?,
        })
    }

    /// The arm inside.
    #[must_use]
    pub fn inner(&self) -> &A {
        &self.arm
    }

    /// The arm inside, mutably (e.g. to advance a simulation). Commands sent through it bypass
    /// the envelope.
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.arm
    }

    /// Takes the arm out.
    #[must_use]
    pub fn into_inner(self) -> A {
        self.arm
    }

    /// The envelope.
    #[must_use]
    pub fn envelope(&self) -> &Envelope {
        &self.envelope
    }

    fn stop_instead(&mut self) -> Result<(), GuardedError<A::Error>> {
        self.arm.send(&Command::Stop).map_err(GuardedError::Arm)
    }
}

impl<A: Arm> Arm for Guarded<A>
where
    A::Error: 'static,
{
    type Error = GuardedError<A::Error>;

    fn state(&mut self) -> Result<ArmState, Self::Error> {
        self.arm.state().map_err(GuardedError::Arm)
    }

    fn send(&mut self, command: &Command) -> Result<(), Self::Error> {
        let state = self.arm.state().map_err(GuardedError::Arm)?;
        if let Some(fault) = state.fault {
            self.envelope.reset();
            self.stop_instead()?;
            return Err(GuardedError::Faulted(fault));
        }
        match self.envelope.filter(&state, command) {
            Ok(safe) => self.arm.send(&safe).map_err(|e| {
                self.envelope.reset();
                GuardedError::Arm(e)
            }),
            Err(refusal) => {
                self.stop_instead()?;
                Err(GuardedError::Refused(refusal))
            }
        }
    }
}
